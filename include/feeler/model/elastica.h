// The elastica: a cantilever (clamped at A, free at the tip) of bending
// stiffness EI and length L under a dead point load at the tip, solved without
// the small-deflection assumption. Reference for the large-deflection
// approximations (measurement_model.h) and source of the ground-truth table
// that RodStatics uses when large deflection is enabled.
//
// Method: arc length s ∈ [0, L], slope φ(s), curvature κ = φ', position
// (x, y) in A. For a tip force F = (F_x, F_y) (in A) the bending moment is
// M(s) = EI κ(s) = (x_L − x) F_y − (y_L − y) F_x, hence
//   EI φ'' = sin φ F_x − cos φ F_y,   φ(0) = 0,   φ'(L) = 0 (no tip moment),
// a two-point boundary-value problem solved by shooting on κ(0) (secant with a
// bisection fallback), integrating (φ, κ, x, y) with classical RK4 on `steps`
// equal arc-length steps (RK4 global error ∝ h⁴: 400 steps give the tip to
// ~1e-12 m for the default rod). Only the dimensionless load F L²/EI matters.
//
// Sign convention: Γ = EI κ(0) is the moment the rod applies to the sensor
// (SYSTEM.md §2: Γ = c ψ > 0 for ψ > 0).
//
// These functions allocate nothing but are not meant for a 1 kHz loop (a
// solve is ~10⁴–10⁵ flops); tabulate (ElasticaTable) for per-step use.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "feeler/model/scalar.h"

namespace feeler::model {

struct ElasticaOptions {
  int steps = 400;           ///< RK4 steps along the rod, >= 10.
  double tolerance = 1e-13;  ///< On the tip curvature times L (dimensionless).
  int max_iterations = 100;  ///< Shooting iterations.
  /// A guess of the dimensionless base curvature κ(0)·L (= Γ L/EI), for
  /// example extrapolated from neighbouring solutions in a sweep; NaN: the
  /// small-deflection value F_y L²/EI.
  double initial_curvature = std::numeric_limits<double>::quiet_NaN();

  bool IsValid(std::string* error) const;
};

struct ElasticaSolution {
  bool converged = false;
  int iterations = 0;
  Eigen::Vector2d p_AT = Eigen::Vector2d::Zero();  ///< Tip in A (m).
  double chord_angle = 0.0;                        ///< ψ = atan2(y_L, x_L) (rad).
  double chord_length = 0.0;                       ///< |p_AT| (m).
  double tip_slope = 0.0;                          ///< φ(L) (rad).
  double base_moment = 0.0;                        ///< Γ = EI κ(0) (N·m).
  double force = 0.0;  ///< Load magnitude along its direction (N).
};

/// Solves the elastica for a tip load `force` (N, signed) along the direction
/// at angle `direction` (rad, in A: π/2 is perpendicular to the undeformed rod,
/// bending it towards +y_A). EI in N·m², length in m, both > 0 (aborts
/// otherwise: programmer error). converged = false if the shooting fails
/// (loads far beyond the rod's use, F L²/EI > ~20).
ElasticaSolution SolveElastica(double EI, double length, double force, double direction,
                               const ElasticaOptions& options = ElasticaOptions());

/// The elastica whose chord angle is `psi` (rad, |psi| < 1.2), for a load along
/// `direction` (rad, in A), found by bracketing and bisection on the load.
/// converged = false if no load along that direction reaches psi.
ElasticaSolution SolveElasticaForChordAngle(
    double EI, double length, double psi, double direction = M_PI / 2,
    const ElasticaOptions& options = ElasticaOptions());

/// The perpendicular-load elastica tabulated against the chord angle, in
/// dimensionless form (chord length / L and Γ L / EI as functions of ψ), so
/// one table serves any rod. Built once (allocates); lookups are O(1),
/// allocation-free, linear interpolation on a uniform ψ grid (interpolation
/// error < 1e-7 L for the default grid). Odd/even symmetry in ψ is used;
/// |ψ| beyond max_psi is clamped to max_psi.
class ElasticaTable {
 public:
  /// max_psi in (0, 1.2] rad, intervals >= 8.
  explicit ElasticaTable(double max_psi = 0.8, int intervals = 640);

  double max_psi() const { return max_psi_; }
  /// Chord length / L at the chord angle ψ. Templated on the scalar for
  /// automatic differentiation: the segment from the scalar part of ψ, then
  /// the same linear interpolation (its derivative is the segment's slope,
  /// zero beyond max_psi); the double instantiation is the plain lookup.
  template <typename T>
  T ChordLengthRatio(const T& psi) const {
    using std::abs;
    return Interpolate(chord_ratio_, abs(psi));
  }
  /// Γ L / EI at the chord angle ψ (odd in ψ; ≈ 3ψ for small ψ).
  double MomentRatio(double psi) const;
  /// The chord angle ψ (rad) whose MomentRatio is m: the exact inverse of the
  /// table's piecewise-linear MomentRatio (it increases with ψ), odd in m;
  /// beyond the table's last moment, the last segment extended.
  double ChordAngleFromMomentRatio(double m) const;

 private:
  template <typename T>
  T Interpolate(const std::vector<double>& table, const T& abs_psi) const {
    const double a = ScalarPart(abs_psi);
    if (!(a >= 0.0)) return T(std::numeric_limits<double>::quiet_NaN());  // NaN in.
    const T u = (max_psi_ < a ? T(max_psi_) : abs_psi) / step_;
    const int n = static_cast<int>(table.size()) - 1;
    int i = static_cast<int>(ScalarPart(u));
    if (i >= n) i = n - 1;
    const T t = u - static_cast<double>(i);
    return table[i] + t * (table[i + 1] - table[i]);
  }

  double max_psi_;
  double step_;
  std::vector<double> chord_ratio_;   // at ψ_k = k step_
  std::vector<double> moment_ratio_;  // Γ L / EI at ψ_k
};

}  // namespace feeler::model
