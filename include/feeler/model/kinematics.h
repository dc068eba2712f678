// Kinematics of the antenna tip (SYSTEM.md §7), templated on the scalar so that
// ceres::Jet (or any type with the usual math functions found by ADL) flows
// through for automatic differentiation. Header-only; no Ceres include here.
//
//   p_AT(ψ)  = (L cos ψ, L sin ψ, 0)                       nominal chord
//            = (L − 0.6 w²/L, w, 0), w from tan ψ = w / (L − 0.6 w²/L)
//                                                           large-deflection
//   p_WT     = p_WB + R_WB (p_BA + Rz(θ) p_AT(ψ))
//   p_WC     = p_WT − r n_W                                 wall point touched
//
// The large-deflection form is the Euler–Bernoulli tip load shape with the
// inextensibility correction (axial tip shortening 0.6 w²/L, w the lateral
// deflection), written so that the chord keeps the angle ψ: its chord length is
// L − 0.1 w²/L + O(w⁴). Against the elastica of a tip load perpendicular to the
// undeformed rod (test/model/elastica_test.cc measures it, default rod L=0.491 m):
//   nominal chord: tip within 0.1 mm for |ψ| ≤ 0.045 rad
//   large-deflection form: tip within 0.1 mm for |ψ| ≤ 0.175 rad,
//                          x-shortening within 1 % for |ψ| ≤ 0.17 rad
//   (the nominal chord's shortening L(1 − cos ψ) is 17 % short at any ψ).
// Beyond that use RodStatics with the elastica table (rod.h).
//
// Frames: W world, B body (centre of mass, FLU), A antenna base (on the motor
// axis, rotating with motor 1), T tip-sphere centre (SYSTEM.md §2). Units SI.
// Quaternions are Hamilton, stored x, y, z, w (Eigen's coefficient order).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace feeler::model {

/// Rotation about +z by `angle` (rad), counter-clockwise.
template <typename T>
Eigen::Matrix<T, 3, 3> RotZ(const T& angle) {
  using std::cos;
  using std::sin;
  const T c = cos(angle);
  const T s = sin(angle);
  Eigen::Matrix<T, 3, 3> R;
  R << c, -s, T(0), s, c, T(0), T(0), T(0), T(1);
  return R;
}

/// Lateral tip deflection w (m) of the large-deflection form for the chord
/// angle ψ (rad): the root of 0.6 tan ψ w²/L + w − L tan ψ = 0 nearest to
/// L tan ψ, written without cancellation (smooth through ψ = 0). Valid for
/// |ψ| < π/2.
template <typename T>
T LargeDeflectionLateral(const T& psi, const T& length) {
  using std::sqrt;
  using std::tan;
  const T t = tan(psi);
  return T(2.0) * length * t / (T(1.0) + sqrt(T(1.0) + T(2.4) * t * t));
}

/// p_AT: the tip-sphere centre in A for the deflection ψ (rad) of a rod of
/// length `length` (m, base clamp to sphere centre). `large_deflection` selects
/// the inward-shortening form (the large_deflection effect); false gives the
/// nominal chord of length L.
template <typename T>
Eigen::Matrix<T, 3, 1> TipPositionInA(const T& psi, const T& length,
                                      bool large_deflection) {
  using std::cos;
  using std::sin;
  Eigen::Matrix<T, 3, 1> p_AT;
  if (large_deflection) {
    const T w = LargeDeflectionLateral(psi, length);
    p_AT << length - T(0.6) * w * w / length, w, T(0);
  } else {
    p_AT << length * cos(psi), length * sin(psi), T(0);
  }
  return p_AT;
}

/// p_WT = p_WB + R_WB (p_BA + Rz(θ) p_AT(ψ)).
///   q_WB, p_WB: the ROV pose X_WB (q_WB need not be normalised: it is used
///     through its normalised rotation matrix).
///   p_BA: the motor axis in B (m), (h, 0, z_a) by default.
///   theta: motor angle θ (rad); psi: deflection ψ (rad); length: L (m).
template <typename T>
Eigen::Matrix<T, 3, 1> TipPositionInW(const Eigen::Quaternion<T>& q_WB,
                                      const Eigen::Matrix<T, 3, 1>& p_WB,
                                      const Eigen::Matrix<T, 3, 1>& p_BA, const T& theta,
                                      const T& psi, const T& length,
                                      bool large_deflection) {
  const Eigen::Matrix<T, 3, 3> R_WB = q_WB.normalized().toRotationMatrix();
  return p_WB +
         R_WB * (p_BA + RotZ(theta) * TipPositionInA(psi, length, large_deflection));
}

/// Array form for Ceres parameter blocks: q_WB[4] = (x, y, z, w), p_WB[3],
/// p_BA[3]; writes p_WT[3].
template <typename T>
void TipPositionInW(const T* q_WB, const T* p_WB, const T* p_BA, const T& theta,
                    const T& psi, const T& length, bool large_deflection, T* p_WT) {
  const Eigen::Quaternion<T> q(q_WB[3], q_WB[0], q_WB[1], q_WB[2]);
  Eigen::Map<Eigen::Matrix<T, 3, 1>> out(p_WT);
  out = TipPositionInW(q, Eigen::Matrix<T, 3, 1>(p_WB[0], p_WB[1], p_WB[2]),
                       Eigen::Matrix<T, 3, 1>(p_BA[0], p_BA[1], p_BA[2]), theta, psi,
                       length, large_deflection);
}

/// p_WC = p_WT − r n_W: the wall point touched by a tip sphere of radius r (m)
/// centred at p_WT, n_W the unit wall normal pointing out of the wall (the
/// caller normalises it; r = 0 gives the sphere centre).
template <typename T>
Eigen::Matrix<T, 3, 1> WallContactPoint(const Eigen::Matrix<T, 3, 1>& p_WT,
                                        const Eigen::Matrix<T, 3, 1>& n_W,
                                        const T& radius) {
  return p_WT - radius * n_W;
}

/// Planar form of SYSTEM.md §7 for the ROV at (x, y, φ) and p_BA = (h, 0):
/// the tip (x_t, y_t) with the nominal chord (large_deflection = false) or the
/// shortened one.
template <typename T>
Eigen::Matrix<T, 2, 1> PlanarTipPosition(const T& x, const T& y, const T& yaw, const T& h,
                                         const T& theta, const T& psi, const T& length,
                                         bool large_deflection) {
  using std::cos;
  using std::sin;
  const Eigen::Matrix<T, 3, 1> p_AT = TipPositionInA(psi, length, large_deflection);
  const T a = yaw + theta;
  Eigen::Matrix<T, 2, 1> p;
  p << x + h * cos(yaw) + cos(a) * p_AT.x() - sin(a) * p_AT.y(),
      y + h * sin(yaw) + sin(a) * p_AT.x() + cos(a) * p_AT.y();
  return p;
}

}  // namespace feeler::model
