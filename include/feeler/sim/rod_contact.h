// The contact of the rod with a wall, as the simulator's truth solves it at
// every step (SYSTEM.md §6, §7, §10): the tip sphere, the shaft (the
// shaft_contact effect) and Coulomb stick–slip at the tip (contact_friction).
//
// Geometry. The rod lies in the plane z = z_A; the base A is at p_WA and x_A
// points at angle_W about z_W. ψ is the tip chord angle, the tip centre is
// p_WT = p_WA + Rz(angle_W) p_AT(ψ) with p_AT from RodStatics.
//
// Tip contact (always): the sphere touches when SignedDistance(p_WT(ψ)) < r
// after the free step; ψ is projected onto SignedDistance(p_WT(ψ)) = r (regula
// falsi, |residual| < 1e-10 m). Without friction the chord is rigid: the wall
// force on the tip is Γ/L along the chord normal (the thesis's model, no axial
// force).
//
// Out of the sweep plane (tip contact without friction): the rod is round, so
// it bends as easily up or down as sideways. A wall normal n with a vertical
// component pushes the tip out of the plane: the tip slides along the surface
// until the wall's force, along n, is the bending load of the rod. The tip of
// a rod bent by (ψ, χ) is X(β) (1, tan ψ, tan χ) in A (MeasurementModel); a
// tip load F bends both planes alike (w_y : w_z = F_y : F_z, the same EI,
// whatever the axial load), so the equilibrium is tan χ / tan ψ = n_z / n_y
// in A (|n_z / n_y| capped at 2). Solved as a root in χ of
// g(χ) = tan χ − tan ψ(χ) n_z/n_y(χ), ψ(χ) on the contact surface for that χ
// (regula falsi as above, bracketed from either side): g changes sign between
// 0 and ±|ψ|; where the normal jumps (a concave crease between two mesh faces:
// the tip touches both) the root is the crease. The base moment of a round
// rod bent by β in the plane at angle φ about x_A (tan φ = tan χ / tan ψ) is
// Γ(β) along (0, −sin φ, cos φ): Mz = Γ(β) cos φ, My = −Γ(β) sin φ, Mx = 0
// (no torsion). The force is the across-chord load M × p_AT / |p_AT|² plus the
// axial load of the rigid chord that puts its horizontal part along the
// wall's normal (as in the plane; along n itself at a smooth equilibrium), so
// that p_AT × F = M. A vertical normal component of exactly 0 keeps χ = 0 and
// the planar results bit for bit. Out of plane the rod is
// quasi-static: it takes χ at once and drops it at release (no vertical
// mode), and the shaft and friction contacts stay planar.
//
// Shaft contact (shaft_contact on): the rod's centreline for a point load F at
// distance a is the Euler–Bernoulli shape (small deflection, lateral along y_A)
//   y(x) = y_a x² (3a − x) / (2a³)       x <= a,
//   y(x) = y_a + (3 y_a / 2a)(x − a)      x >  a,
// with y_a = F a³ / (3EI) and base moment Γ = F a = 3EI y_a / a² = (3EI/a)·(y_a/a)
// (SYSTEM.md §6: Γ = (3EI/a) Δθ with Δθ = y_a/a). The tip chord is
// ψ = atan2(y(L), L). The free rod's shape is the tip-load shape (a = L); a
// rod that was in shaft contact at a keeps that shape's a for the release test.
// When the centreline over x in [0, L − r − 0.03 L] (the last part is covered
// by the tip sphere) crosses the wall (the signed distance sampled at 40 points
// and refined around the deepest; narrow features between samples by
// FirstContactAlongSegment on the segments the 1-Lipschitz bound cannot clear),
// (a, y_a) are
// solved so that the centreline touches the wall at x = a: for a given a, y_a is
// the root of min_x SignedDistance(centreline(x)) = 0 (regula falsi), then a is
// moved to the x of that minimum, until it moves less than 1e-7 m. The contact
// point is the centreline point at a (on the wall within 1e-9 m), the force on
// the sensor is F = Γ/a along y_A. One contact at a time: a shaft contact takes
// over from a tip contact (the shaft nearer the base is hit first).
//
// Friction (contact_friction on, μ = value): while sticking the tip centre stays
// at its anchor; the chord points at it and the chord-length mismatch
// δ = |p_AT(ψ)| − |anchor − A| is taken by the bent rod as a beam-column: an
// axial force P magnifies the bend by 1/(1 − P/P_cr) (P_cr = π² EI / 4L²), the
// shortening s0 = 0.6 L sin²ψ (+ P_cr L/EA, the straight rod's compliance) by
// its square, so P = P_cr (1 − 1/√(1 + δ/s0)) (compression positive, below
// P_cr; linear stiffness P_cr / 2 s0 for small δ). The wall force on the tip
// is F = (Γ/ρ) e⊥ − P e∥ (ρ = |anchor − A|);
// with the wall normal n and tangent t, N = F·n, T = F·t. It sticks while
// |T| <= μ N; otherwise the anchor slides along the wall (against T) to where
// |T| = μ N. First touch anchors at the frictionless point. Fx in A is the axial
// force; Γ differs from the frictionless value because ψ points at the anchor.
// Note: for μ → 0 this is the compliant frictionless equilibrium (F ∥ n), not
// the rigid-chord frictionless model used when the effect is off.
//
// Release: when the free rod (its shape for the last contact) no longer crosses
// the wall. With friction, an anchor where N < 0 (the wall would have to pull)
// lets go: the tip takes the frictionless position.
#pragma once

#include <Eigen/Core>

#include "feeler/config/system_config.h"
#include "feeler/geometry/wall.h"
#include "feeler/model/rod.h"

namespace feeler::sim {

/// The rod base: A's origin in W and the direction of x_A (rad about z_W).
struct RodBase {
  Eigen::Vector3d p_WA = Eigen::Vector3d::Zero();
  double angle_W = 0.0;
};

enum class ContactKind { kFree = 0, kTip = 1, kShaft = 2 };

/// The contact state after a solve; also the memory for the next one.
struct RodContact {
  ContactKind kind = ContactKind::kFree;
  double psi = 0.0;    ///< Tip chord angle (rad).
  double gamma = 0.0;  ///< Base moment Γ (N·m); in contact only (free: 0).
  /// Distance a of the load along the rod (m); L for the tip and the free rod.
  double load_distance = 0.0;
  double shaft_deflection = 0.0;        ///< y_a (m), shaft contact only.
  Eigen::Vector3d p_WC{NAN, NAN, NAN};  ///< Contact point (wall), NaN when free.
  Eigen::Vector3d p_WT = Eigen::Vector3d::Zero();  ///< Tip-sphere centre.
  /// The force the rod applies to the sensor from the contact, (x_A, y_A) (N).
  Eigen::Vector2d force_A = Eigen::Vector2d::Zero();
  /// Chord angle out of the sweep plane (rad, about −y_A: up is positive);
  /// 0 for a vertical wall, the shaft and friction contacts.
  double chi = 0.0;
  /// The rest of the wrench the rod applies to the sensor, in A: the force
  /// along z_A (N) and the moments about x_A, y_A (N·m); Mz is `gamma`.
  double force_z = 0.0, moment_x = 0.0, moment_y = 0.0;
  bool stuck = false;  ///< Friction: the tip sticks at p_WT.
  /// No deflection below 1.4 rad keeps the tip out (head-on contact).
  bool unresolved = false;

  bool in_contact() const { return kind != ContactKind::kFree; }
};

class RodContactModel {
 public:
  /// `wall` may be null (no contact ever). Pointers must outlive the model.
  /// effects: shaft_contact, contact_friction (value μ).
  RodContactModel(const geometry::Wall* wall, const model::RodStatics* statics,
                  const config::RodConfig& rod, const config::ModelEffects& effects);

  /// The contact for the base `base` and the free rod's tip chord `psi_free`,
  /// given the previous contact `prev` (shape and friction anchor). Pure: the
  /// caller keeps the result as the next `prev`.
  RodContact Resolve(const RodBase& base, double psi_free, const RodContact& prev) const;

  /// p_WT for ψ.
  Eigen::Vector3d TipPosition(const RodBase& base, double psi) const;
  /// p_WT for ψ in the sweep plane and χ out of it (χ = 0: TipPosition(ψ)).
  Eigen::Vector3d TipPosition(const RodBase& base, double psi, double chi) const;
  /// The centreline's lateral deflection y(x) for a load at a with y(a) = y_a.
  static double ShaftShape(double x, double a, double y_a);
  /// y_a of the shape with load at a whose tip chord is ψ.
  double LoadDeflectionForChord(double psi, double a) const;
  /// The end of the searched shaft, L − r − 0.03 L (m).
  double shaft_end() const { return shaft_end_; }
  double friction_coefficient() const { return mu_; }

 private:
  Eigen::Vector3d CentrelinePoint(const RodBase& base, double x, double a,
                                  double y_a) const;
  bool FirstShaftCrossing(const RodBase& base, double a, double y_a, double* x) const;
  /// min over the shaft of the centreline's signed distance, and where. Exact
  /// (refined) when it may be below `refine_below`, else a sampled value above it;
  /// `lower_bound` (optional): a bound below the minimum from the samples.
  double MinClearance(const RodBase& base, double a, double y_a, double* x_min,
                      double refine_below = INFINITY,
                      double* lower_bound = nullptr) const;
  bool SolveShaft(const RodBase& base, double x_hit, double y0, RodContact* out) const;
  bool SolveTip(const RodBase& base, double psi_free, RodContact* out) const;
  void Friction(const RodBase& base, const Eigen::Vector3d& anchor,
                RodContact* out) const;
  void EvaluateAnchor(const RodBase& base, const Eigen::Vector3d& anchor, double* psi,
                      double* gamma, Eigen::Vector2d* force_A, double* normal,
                      double* tangential, Eigen::Vector3d* t_W) const;
  double TipResidual(const RodBase& base, double psi, double chi = 0.0) const;
  /// ψ on the contact surface for a given χ, bracketed from `psi_start`.
  bool SolveTipPsi(const RodBase& base, double psi_start, double chi, double* psi) const;

  const geometry::Wall* wall_;
  const model::RodStatics* statics_;
  double length_;
  double radius_;
  double EI_;
  double EA_;
  double p_cr_;
  bool shaft_;
  bool friction_;
  double mu_;
  double shaft_end_;
};

}  // namespace feeler::sim
