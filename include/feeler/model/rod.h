// Rod statics (SYSTEM.md §6): the base moment against the deflection, contact
// along the rod, the tip position p_AT with or without the large-deflection
// correction, the wall point touched by the tip sphere; and the rod's lumped
// and distributed masses (with water added mass) shared by the dynamic models.
//
// Range of validity of the tip-position forms, measured against the elastica
// of a perpendicular tip load for the default rod (test/model/rod_test.cc,
// RodStatics.ApproximationRangesAgainstElastica):
//   effect off     p_AT = L (cos ψ, sin ψ, 0): tip within 0.1 mm for |ψ| ≤ 0.045 rad
//   kQuadratic     (L − 0.6 w²/L, w, 0):    tip within 0.1 mm for |ψ| ≤ 0.175 rad,
//                  x-shortening within 1 % of the elastica's for |ψ| ≤ 0.17 rad
//   kElastica      tabulated elastica (exact for a perpendicular dead load up to
//                  |ψ| = 0.8 rad; a load inclined to the rod, e.g. a wall
//                  normal far from y_A, bends it differently at large ψ).
// The linear moment Γ = c ψ is within 1 % of the elastica's for |ψ| ≤ 0.245 rad;
// the nominal chord's x-shortening L(1 − cos ψ) is 17 % short of it at any ψ.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>

#include "feeler/config/system_config.h"
#include "feeler/model/measurement_model.h"

namespace feeler::model {

/// The masses of the rod and sphere, in the medium, with the effect switches
/// applied (added mass only if effects.added_mass.enabled).
struct RodMassProperties {
  double rod_mass_kg = 0.0;           ///< Structural rod mass.
  double rod_added_mass_kg = 0.0;     ///< ρ C_A π d²/4 · L (0 if off).
  double sphere_mass_kg = 0.0;        ///< Structural sphere mass.
  double sphere_added_mass_kg = 0.0;  ///< C_A ρ (4/3) π r³ (0 if off).
  /// Tip-lumped mass of the single-mode model: sphere + added sphere +
  /// 33/140 (rod + added rod).
  double lumped_mass_kg = 0.0;
  /// Mass per length of the beam including added mass (kg/m).
  double mass_per_length_kg_m = 0.0;
  /// Tip mass of the beam model: sphere + its added mass (kg).
  double tip_mass_kg = 0.0;
};

RodMassProperties ComputeRodMass(const config::RodConfig& rod,
                                 const config::TipConfig& tip,
                                 const config::ModelEffects& effects,
                                 double fluid_density_kg_m3);

/// Bending stiffness EI with the stiffness_scale effect applied (N·m²).
double EffectiveEI(const config::RodConfig& rod, const config::ModelEffects& effects);

class RodStatics {
 public:
  /// How p_AT is computed when effects.large_deflection is enabled.
  enum class LargeDeflectionModel {
    kQuadratic,  ///< 0.6 w²/L shortening (measurement_model.h).
    kElastica,   ///< Tabulated elastica (ground truth for the simulator).
  };
  struct Options {
    /// Used only when effects.large_deflection.enabled.
    LargeDeflectionModel large_deflection_model = LargeDeflectionModel::kElastica;
  };

  /// rod: L, EI; tip: the sphere radius (used if effects.tip_sphere_radius is
  /// enabled, else 0); effects: stiffness_scale, large_deflection,
  /// tip_sphere_radius. Aborts on an invalid rod config (programmer error: the
  /// config is validated when loaded).
  RodStatics(const config::RodConfig& rod, const config::TipConfig& tip,
             const config::ModelEffects& effects, const Options& options);
  RodStatics(const config::RodConfig& rod, const config::TipConfig& tip,
             const config::ModelEffects& effects)
      : RodStatics(rod, tip, effects, Options()) {}

  double length() const { return length_m_; }
  double EI() const { return EI_; }
  /// c = 3 EI / L (N·m/rad), stiffness_scale applied.
  double stiffness() const { return 3.0 * EI_ / length_m_; }
  /// r (m): the configured sphere radius, or 0 if the effect is off.
  double tip_radius() const { return tip_radius_m_; }
  bool large_deflection() const { return large_deflection_; }

  /// Γ = c ψ (N·m) for ψ in rad. With large deflection and the elastica model,
  /// the elastica's moment at the chord angle ψ (|ψ| clamped to 0.8 rad).
  double MomentFromDeflection(double psi) const;
  /// The chord angle ψ (rad) of the base moment Γ (N·m): the inverse of
  /// MomentFromDeflection. Γ / c, or with large deflection and the elastica
  /// model the elastica's chord angle (it stiffens, Γ / (c ψ) ≈ 1 + 0.15 ψ²:
  /// Γ / c is 1.2 mrad long at ψ = 0.2 rad, 0.6 mm at the tip).
  double DeflectionFromMoment(double moment) const;

  /// Contact at distance a (m, 0 < a ≤ L) along the rod, the base turned Δθ
  /// (rad) past first touch: Γ = 3 EI Δθ / a (N·m). Returns NaN if a ≤ 0.
  double ContactMoment(double delta_theta, double contact_distance) const;
  /// Contact distance from the slope dΓ/dθ (N·m/rad) during a tap:
  /// a = 3 EI / slope (m). Returns NaN if the slope is not > 0.
  double ContactDistanceFromSlope(double moment_slope) const;

  /// The measurement model of this rod (measurement_model.h): its chord form
  /// (nominal, or the large-deflection model if the effect is enabled), the
  /// tip radius r and the rod's radius for shaft contacts. It gives p_AT,
  /// p_WT and the wall point touched, in double or ceres::Jet.
  const MeasurementModel& model() const { return model_; }

  /// p_AT (m, in A) for the deflection ψ (rad): model().TipPositionInA(ψ).
  Eigen::Vector3d TipPositionInA(double psi) const { return model_.TipPositionInA(psi); }
  /// p_WT = p_WB + R_WB (p_BA + Rz(θ) p_AT(ψ)) (m) for the ROV pose X_WB, the
  /// motor axis p_BA in B (m), θ and ψ (rad).
  Eigen::Vector3d TipPositionInW(const Eigen::Isometry3d& X_WB,
                                 const Eigen::Vector3d& p_BA, double theta,
                                 double psi) const;
  /// Tip shortening along x_A, L − x_AT(ψ) (m).
  double Shortening(double psi) const { return length_m_ - TipPositionInA(psi).x(); }

  /// p_WC = p_WT − r n_W with r = tip_radius(); n_W is normalised here
  /// (a zero normal returns p_WT).
  Eigen::Vector3d WallPoint(const Eigen::Vector3d& p_WT,
                            const Eigen::Vector3d& n_W) const;

 private:
  double length_m_;
  double EI_;
  double tip_radius_m_;
  bool large_deflection_;
  Options options_;
  // The shared process-wide table; null unless large deflection uses the elastica.
  const ElasticaTable* table_;
  MeasurementModel model_;
};

/// The process-wide perpendicular-load elastica table (built on first use,
/// thread-safe, |ψ| ≤ 0.8 rad).
const ElasticaTable& SharedElasticaTable();

}  // namespace feeler::model
