// SO(3) helpers: the skew-symmetric matrix of a vector, the exponential map
// (rotation vector → unit quaternion or rotation matrix) and its inverse, the
// logarithm. A rotation vector φ is the axis times the angle (rad), in the
// frame the rotation acts in: R = Exp(φ) rotates by |φ| about φ/|φ|.
//
// Templated on the scalar so that ceres::Jet flows through them; the
// small-angle branches are first order, so derivatives at φ = 0 are right
// (dExp/dφ at 0 = ½ on the quaternion's vector part). Header only, fixed-size
// Eigen types: nothing allocates.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace feeler::common::so3 {

template <typename T>
using Vector3 = Eigen::Matrix<T, 3, 1>;
template <typename T>
using Matrix3 = Eigen::Matrix<T, 3, 3>;

/// [v]×, the matrix with [v]× w = v × w (the "hat" of v).
template <typename T>
Matrix3<T> Skew(const Vector3<T>& v) {
  Matrix3<T> m;
  m << T(0), -v.z(), v.y(), v.z(), T(0), -v.x(), -v.y(), v.x(), T(0);
  return m;
}

/// The unit quaternion of the rotation vector φ (rad). Below |φ| = 1e-12 the
/// first-order (1, φ/2), normalised; its error, O(|φ|²), is below 1e-24.
template <typename T>
Eigen::Quaternion<T> Exp(const Vector3<T>& phi) {
  const T angle = phi.norm();
  if (angle < T(1e-12)) {
    return Eigen::Quaternion<T>(T(1), T(0.5) * phi.x(), T(0.5) * phi.y(),
                                T(0.5) * phi.z())
        .normalized();
  }
  return Eigen::Quaternion<T>(Eigen::AngleAxis<T>(angle, phi / angle));
}

/// The rotation matrix of the rotation vector φ (rad): Exp(φ) as a matrix.
template <typename T>
Matrix3<T> ExpMatrix(const Vector3<T>& phi) {
  return Exp(phi).toRotationMatrix();
}

/// The rotation vector of the unit quaternion q, with angle in [0, π]: q and
/// −q give the same vector. At exactly π the axis's sign is the one of q's
/// vector part (either is right). Below a vector-part norm of machine epsilon
/// the first-order 2·vec/w.
template <typename T>
Vector3<T> Log(const Eigen::Quaternion<T>& q) {
  using std::abs;
  using std::atan2;
  T n = q.vec().norm();
  if (n < T(Eigen::NumTraits<double>::epsilon())) return T(2) * q.vec() / q.w();
  const T angle = T(2) * atan2(n, abs(q.w()));
  if (q.w() < T(0)) n = -n;
  return q.vec() / n * angle;
}

/// The rotation vector of the rotation matrix R (angle in [0, π]).
template <typename T>
Vector3<T> LogMatrix(const Matrix3<T>& R) {
  return Log(Eigen::Quaternion<T>(R));
}

/// The right Jacobian of SO(3) at φ: Exp(φ + δ) ≈ Exp(φ) Exp(J_r(φ) δ)
/// (Forster et al. 2017, eq. 8). Second-order series below |φ| = 1e-8.
template <typename T>
Matrix3<T> RightJacobian(const Vector3<T>& phi) {
  using std::cos;
  using std::sin;
  const T a = phi.norm();
  const Matrix3<T> W = Skew(phi);
  if (a < T(1e-8)) return Matrix3<T>::Identity() - T(0.5) * W + W * W / T(6);
  return Matrix3<T>::Identity() - (T(1) - cos(a)) / (a * a) * W +
         (a - sin(a)) / (a * a * a) * W * W;
}

/// The inverse of the right Jacobian at φ (|φ| < 2π).
template <typename T>
Matrix3<T> InverseRightJacobian(const Vector3<T>& phi) {
  using std::cos;
  using std::sin;
  const T a = phi.norm();
  const Matrix3<T> W = Skew(phi);
  if (a < T(1e-8)) return Matrix3<T>::Identity() + T(0.5) * W + W * W / T(12);
  return Matrix3<T>::Identity() + T(0.5) * W +
         (T(1) / (a * a) - (T(1) + cos(a)) / (T(2) * a * sin(a))) * W * W;
}

}  // namespace feeler::common::so3
