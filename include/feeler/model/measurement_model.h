// The measurement model (SYSTEM.md §6, §7): where the tip-sphere centre and
// the wall point touched are for a deflection ψ, a motor angle θ and the ROV
// pose. The one place these are written: the simulator's truth, rod contact,
// the contact localiser (its Jacobians by automatic differentiation) and
// estimator factors all call it. Templated on the scalar so that ceres::Jet
// (or any type with the usual math functions found by ADL and a scalar part
// `a`, scalar.h) flows through; header-only templates, no Ceres include here.
//
//   p_AT(ψ)     tip-sphere centre in A, one of three chord forms:
//     kNominal    L (cos ψ, sin ψ, 0)                        (chord of length L)
//     kQuadratic  (L − 0.6 w²/L, w, 0), tan ψ = w / (L − 0.6 w²/L): the
//                 Euler–Bernoulli tip-load shape with the inextensibility
//                 correction (axial tip shortening 0.6 w²/L), written so that
//                 the chord keeps the angle ψ; its length is L − 0.1 w²/L + O(w⁴)
//     kElastica   ℓ(ψ) (cos ψ, sin ψ, 0), ℓ/L from the elastica table
//                 (linear interpolation on its ψ grid: the derivative is the
//                 slope of the segment ψ falls in, and zero beyond max_psi)
//   p_AT(ψ, χ)  the tip of a rod bent out of the sweep plane too (a round
//               rod: the same stiffness in every bending plane). ψ and χ are
//               the chord's angles projected on the x_A–y_A and x_A–z_A
//               planes, p_AT = X(β) (1, tan ψ, tan χ), tan²β = tan²ψ + tan²χ,
//               X(β) the axial coordinate of the chord form above at the
//               total chord angle β (the form turned into the bending plane).
//               χ = 0 gives p_AT(ψ) (to rounding).
//   p_AX(ψ, a)  the loaded point on the rod's axis: the tip p_AT(ψ), or for a
//               point load at 0 < a < 0.999 L along the shaft (a, w(a), 0)
//               with w(a) = Γ a²/(3EI), Γ = c ψ (small deflection, whatever
//               the chord form)
//   p_AC        = p_AX − ρ n_A, the wall point touched; ρ = r (the tip
//               sphere) or the rod's radius (shaft), n_A the unit wall normal
//               out of the wall, in A (a tilt out of the sweep plane allowed)
//   p_BX        = p_BA + Rz(θ) p_AX
//   p_WX        = p_WB + R_WB p_BX
//
// Range of the chord forms against the elastica of a perpendicular tip load
// (default rod L = 0.491 m; test/model/rod_test.cc measures them):
//   kNominal    tip within 0.1 mm for |ψ| ≤ 0.045 rad (its shortening
//               L(1 − cos ψ) is 17 % short of the elastica's at any ψ)
//   kQuadratic  tip within 0.1 mm for |ψ| ≤ 0.175 rad, x-shortening within
//               1 % for |ψ| ≤ 0.17 rad
//   kElastica   exact for a perpendicular dead load up to |ψ| = 0.8 rad
//
// Frames: W world, B body, A antenna base (on the motor axis, rotating with
// motor 1), T tip-sphere centre, C wall point touched (SYSTEM.md §2). SI units.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <string>

#include "feeler/model/elastica.h"
#include "feeler/model/scalar.h"

namespace feeler::model {

template <typename T>
using Vector3 = Eigen::Matrix<T, 3, 1>;
template <typename T>
using Matrix3 = Eigen::Matrix<T, 3, 3>;

/// Rotation about +z by `angle` (rad), counter-clockwise.
template <typename T>
Matrix3<T> RotZ(const T& angle) {
  using std::cos;
  using std::sin;
  const T c = cos(angle);
  const T s = sin(angle);
  Matrix3<T> R;
  R << c, -s, T(0), s, c, T(0), T(0), T(0), T(1);
  return R;
}

/// Lateral tip deflection w (m) of the quadratic form for the chord angle ψ
/// (rad): the root of 0.6 tan ψ w²/L + w − L tan ψ = 0 nearest to L tan ψ,
/// written without cancellation (smooth through ψ = 0). Valid for |ψ| < π/2.
template <typename T>
T LargeDeflectionLateral(const T& psi, const T& length) {
  using std::sqrt;
  using std::tan;
  const T t = tan(psi);
  return T(2.0) * length * t / (T(1.0) + sqrt(T(1.0) + T(2.4) * t * t));
}

/// p_AT of the nominal chord (large_deflection false) or of the quadratic
/// form (true), for a rod of length `length` (m). The elastica form needs the
/// table: MeasurementModel::TipPositionInA.
template <typename T>
Vector3<T> TipPositionInA(const T& psi, const T& length, bool large_deflection) {
  using std::cos;
  using std::sin;
  Vector3<T> p_AT;
  if (large_deflection) {
    const T w = LargeDeflectionLateral(psi, length);
    p_AT << length - T(0.6) * w * w / length, w, T(0);
  } else {
    p_AT << length * cos(psi), length * sin(psi), T(0);
  }
  return p_AT;
}

class MeasurementModel {
 public:
  /// How p_AT(ψ) is computed.
  enum class Chord { kNominal, kQuadratic, kElastica };

  struct Parameters {
    double length_m = 0.491;    ///< L, base clamp to sphere centre (m), > 0.
    double EI_N_m2 = 0.0;       ///< Bending stiffness (N·m²), > 0.
    double tip_radius_m = 0.0;  ///< r (m), >= 0 (0: the sphere centre).
    double rod_radius_m = 0.0;  ///< The rod's radius (m), >= 0, for shaft contacts.
    Chord chord = Chord::kNominal;

    bool IsValid(std::string* error) const;
  };

  /// `table`: the elastica table, required (non-null, outliving the model)
  /// when chord is kElastica, ignored otherwise. Aborts on invalid parameters
  /// or a missing table (programmer errors).
  MeasurementModel(const Parameters& parameters, const ElasticaTable* table);

  const Parameters& parameters() const { return p_; }
  double length() const { return p_.length_m; }
  /// c = 3 EI / L (N·m/rad).
  double stiffness() const { return 3.0 * p_.EI_N_m2 / p_.length_m; }

  /// True when a load at distance a (m) along the rod is a shaft contact
  /// (0 < a < 0.999 L); otherwise it is at the tip.
  bool IsShaftContact(double a) const { return a < 0.999 * p_.length_m && a > 0.0; }
  /// ρ: the offset from the axis to the surface touched, r at the tip, the
  /// rod's radius on the shaft.
  double ContactOffset(double a) const {
    return IsShaftContact(a) ? p_.rod_radius_m : p_.tip_radius_m;
  }

  /// p_AT (m, in A) for the chord angle ψ (rad).
  template <typename T>
  Vector3<T> TipPositionInA(const T& psi) const {
    using std::cos;
    using std::sin;
    switch (p_.chord) {
      case Chord::kElastica: {
        const T l = table_->ChordLengthRatio(psi) * p_.length_m;
        return Vector3<T>(l * cos(psi), l * sin(psi), T(0.0));
      }
      case Chord::kQuadratic:
        return model::TipPositionInA(psi, T(p_.length_m), true);
      case Chord::kNominal:
      default:
        return model::TipPositionInA(psi, T(p_.length_m), false);
    }
  }

  /// p_AT (m, in A) for the chord angles ψ in the sweep plane and χ out of it
  /// (rad, |ψ|, |χ| < π/2): X(β) (1, tan ψ, tan χ), smooth through χ = 0.
  template <typename T>
  Vector3<T> TipPositionInA(const T& psi, const T& chi) const {
    using std::abs;
    using std::atan;
    using std::sqrt;
    using std::tan;
    const T tp = tan(psi), tc = tan(chi);
    const T t2 = tp * tp + tc * tc;
    T x;
    switch (p_.chord) {
      case Chord::kElastica: {
        // β = atan √t² is not differentiable at 0; X is even in χ, so at
        // χ = 0 the in-plane β = |ψ| gives the same value and derivatives.
        const T beta = ScalarPart(tc) == 0.0 ? abs(psi) : atan(sqrt(t2));
        x = table_->ChordLengthRatio(beta) * p_.length_m / sqrt(T(1.0) + t2);
        break;
      }
      case Chord::kQuadratic: {
        const T d = T(1.0) + sqrt(T(1.0) + T(2.4) * t2);
        const T w2 = T(4.0 * p_.length_m * p_.length_m) * t2 / (d * d);
        x = T(p_.length_m) - T(0.6) * w2 / p_.length_m;
        break;
      }
      case Chord::kNominal:
      default:
        x = T(p_.length_m) / sqrt(T(1.0) + t2);
    }
    return Vector3<T>(x, x * tp, x * tc);
  }

  /// The load point of a shaft contact at distance a (m) along the rod, in A:
  /// (a, w(a), 0), w(a) = Γ a²/(3EI) with Γ = c ψ.
  template <typename T>
  Vector3<T> ShaftLoadPointInA(const T& psi, const T& a) const {
    const T k = stiffness() * a * a / (3.0 * p_.EI_N_m2);
    return Vector3<T>(a, k * psi, T(0.0));
  }

  /// The centreline's lateral deflection y(x) (m, along y_A) under a point
  /// load at a (m) that deflects the rod by y_a (m) there (Euler–Bernoulli,
  /// small deflection): y_a x² (3a − x) / (2a³) for x ≤ a, straight beyond,
  /// y_a + 3 y_a (x − a) / (2a). The shaft load point above is (a, y(a)).
  template <typename T>
  static T PointLoadCentreline(const T& x, const T& a, const T& y_a) {
    if (ScalarPart(x) <= ScalarPart(a))
      return y_a * x * x * (3.0 * a - x) / (2.0 * a * a * a);
    return y_a + 1.5 * y_a * (x - a) / a;
  }

  /// p_AX: the tip p_AT(ψ), or the shaft load point when IsShaftContact(a).
  template <typename T>
  Vector3<T> LoadedPointInA(const T& psi, const T& a) const {
    if (IsShaftContact(ScalarPart(a))) return ShaftLoadPointInA(psi, a);
    return TipPositionInA(psi);
  }

  /// p_AC = p_AX − ρ n_A: the wall point touched (m, in A), n_A the unit wall
  /// normal out of the wall in A (not normalised here).
  template <typename T>
  Vector3<T> ContactPointInA(const T& psi, const T& a, const Vector3<T>& n_A) const {
    const double rho = ContactOffset(ScalarPart(a));
    return LoadedPointInA(psi, a) - rho * n_A;
  }

  /// p_AC = p_AT(ψ, χ) − r n_A: the wall point touched by the tip of a rod
  /// bent out of the sweep plane by χ (tip contacts only).
  template <typename T>
  Vector3<T> TipContactPointInA(const T& psi, const T& chi, const Vector3<T>& n_A) const {
    return TipPositionInA(psi, chi) - p_.tip_radius_m * n_A;
  }

  /// A point p_AX of the rod's frame A in B: p_BA + Rz(θ) p_AX.
  template <typename T>
  static Vector3<T> PointInB(const Vector3<T>& p_BA, const T& theta,
                             const Vector3<T>& p_AX) {
    return p_BA + RotZ(theta) * p_AX;
  }
  /// ... and in W: p_WB + R_WB (p_BA + Rz(θ) p_AX).
  template <typename T>
  static Vector3<T> PointInW(const Matrix3<T>& R_WB, const Vector3<T>& p_WB,
                             const Vector3<T>& p_BA, const T& theta,
                             const Vector3<T>& p_AX) {
    return p_WB + R_WB * PointInB(p_BA, theta, p_AX);
  }

  /// p_WT = p_WB + R_WB (p_BA + Rz(θ) p_AT(ψ)): the tip-sphere centre for the
  /// ROV pose (R_WB, p_WB), the motor axis p_BA in B (m), the motor angle θ
  /// and the deflection ψ (rad).
  template <typename T>
  Vector3<T> TipPositionInW(const Matrix3<T>& R_WB, const Vector3<T>& p_WB,
                            const Vector3<T>& p_BA, const T& theta, const T& psi) const {
    return PointInW(R_WB, p_WB, p_BA, theta, TipPositionInA(psi));
  }
  /// p_WT = p_WA + R_WA p_AT(ψ) for the pose of A in W.
  template <typename T>
  Vector3<T> TipPositionFromA(const Matrix3<T>& R_WA, const Vector3<T>& p_WA,
                              const T& psi) const {
    return p_WA + R_WA * TipPositionInA(psi);
  }

  /// p_BC = p_BA + Rz(θ) (p_AX(ψ, a) − ρ n_A): the wall point touched, in B.
  template <typename T>
  Vector3<T> ContactPointInB(const Vector3<T>& p_BA, const T& theta, const T& psi,
                             const T& a, const Vector3<T>& n_A) const {
    return PointInB(p_BA, theta, ContactPointInA(psi, a, n_A));
  }
  /// p_WC = p_WB + R_WB p_BC: the wall point touched, in W.
  template <typename T>
  Vector3<T> ContactPointInW(const Matrix3<T>& R_WB, const Vector3<T>& p_WB,
                             const Vector3<T>& p_BA, const T& theta, const T& psi,
                             const T& a, const Vector3<T>& n_A) const {
    return p_WB + R_WB * ContactPointInB(p_BA, theta, psi, a, n_A);
  }

  /// The point of the tip-loaded rod at half its length, in A, where it bends
  /// most away from its chord: (x_AT/2, 5/16 y_AT, 0) (the cantilever's
  /// y(L/2) = 5/16 of the tip's lateral deflection).
  template <typename T>
  Vector3<T> RodMidpointInA(const T& psi) const {
    const Vector3<T> p_AT = TipPositionInA(psi);
    return Vector3<T>(0.5 * p_AT.x(), 5.0 / 16.0 * p_AT.y(), T(0.0));
  }

 private:
  Parameters p_;
  const ElasticaTable* table_;
};

}  // namespace feeler::model
