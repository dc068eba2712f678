// SO(3) on rotation matrices: the exponential and logarithm maps and the right
// Jacobian, as used by the IMU preintegration (Forster et al. 2017, §III).
//
//   Exp(φ) = I + sin|φ|/|φ| [φ]× + (1 − cos|φ|)/|φ|² [φ]×²
//   Jr(φ)  = I − (1 − cos|φ|)/|φ|² [φ]× + (|φ| − sin|φ|)/|φ|³ [φ]×²
//   Exp(φ + δφ) ≈ Exp(φ) Exp(Jr(φ) δφ)
//
// Below |φ| = 1e-8 rad the series to second order are used. Log takes a
// rotation matrix (orthonormal to rounding) and returns φ with |φ| ≤ π.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace feeler::estimation {

/// [v]×, the matrix with [v]× u = v × u.
inline Eigen::Matrix3d Hat(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

/// Rotation matrix of the rotation vector φ (rad).
inline Eigen::Matrix3d ExpSO3(const Eigen::Vector3d& phi) {
  const double a = phi.norm();
  const Eigen::Matrix3d W = Hat(phi);
  if (a < 1e-8) return Eigen::Matrix3d::Identity() + W + 0.5 * W * W;
  return Eigen::Matrix3d::Identity() + std::sin(a) / a * W +
         (1.0 - std::cos(a)) / (a * a) * W * W;
}

/// Rotation vector (rad, |φ| ≤ π) of the rotation matrix R.
inline Eigen::Vector3d LogSO3(const Eigen::Matrix3d& R) {
  // Through the quaternion: accurate near 0 and near π alike.
  const Eigen::Quaterniond q(R);
  const double w = q.w() < 0 ? -q.w() : q.w();
  const Eigen::Vector3d v =
      q.w() < 0 ? Eigen::Vector3d(-q.vec()) : Eigen::Vector3d(q.vec());
  const double n = v.norm();
  if (n < 1e-10) return 2.0 * v / w;  // 2 atan2(n, w) / n → 2 / w
  return 2.0 * std::atan2(n, w) / n * v;
}

/// Right Jacobian of SO(3) at φ.
inline Eigen::Matrix3d RightJacobianSO3(const Eigen::Vector3d& phi) {
  const double a = phi.norm();
  const Eigen::Matrix3d W = Hat(phi);
  if (a < 1e-8) return Eigen::Matrix3d::Identity() - 0.5 * W + W * W / 6.0;
  return Eigen::Matrix3d::Identity() - (1.0 - std::cos(a)) / (a * a) * W +
         (a - std::sin(a)) / (a * a * a) * W * W;
}

/// Inverse of the right Jacobian at φ (|φ| < 2π).
inline Eigen::Matrix3d InverseRightJacobianSO3(const Eigen::Vector3d& phi) {
  const double a = phi.norm();
  const Eigen::Matrix3d W = Hat(phi);
  if (a < 1e-8) return Eigen::Matrix3d::Identity() + 0.5 * W + W * W / 12.0;
  return Eigen::Matrix3d::Identity() + 0.5 * W +
         (1.0 / (a * a) - (1.0 + std::cos(a)) / (2.0 * a * std::sin(a))) * W * W;
}

}  // namespace feeler::estimation
