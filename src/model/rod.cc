#include "feeler/model/rod.h"

#include <cmath>
#include <limits>

#include "feeler/common/check.h"
#include "feeler/model/elastica.h"

namespace feeler::model {

RodMassProperties ComputeRodMass(const config::RodConfig& rod,
                                 const config::TipConfig& tip,
                                 const config::ModelEffects& effects,
                                 double fluid_density_kg_m3) {
  RodMassProperties m;
  m.rod_mass_kg = rod.mass_kg;
  m.sphere_mass_kg = tip.mass_kg;
  if (effects.added_mass.enabled) {
    const double d = rod.diameter_m;
    m.rod_added_mass_kg = fluid_density_kg_m3 * rod.added_mass_coefficient * M_PI * d *
                          d / 4.0 * rod.length_m;
    const double r = tip.radius_m;
    m.sphere_added_mass_kg =
        tip.added_mass_coefficient * fluid_density_kg_m3 * 4.0 / 3.0 * M_PI * r * r * r;
  }
  m.lumped_mass_kg = m.sphere_mass_kg + m.sphere_added_mass_kg +
                     33.0 / 140.0 * (m.rod_mass_kg + m.rod_added_mass_kg);
  m.mass_per_length_kg_m = (m.rod_mass_kg + m.rod_added_mass_kg) / rod.length_m;
  m.tip_mass_kg = m.sphere_mass_kg + m.sphere_added_mass_kg;
  return m;
}

double EffectiveEI(const config::RodConfig& rod, const config::ModelEffects& effects) {
  return rod.EI() *
         (effects.stiffness_scale.enabled ? effects.stiffness_scale.value : 1.0);
}

const ElasticaTable& SharedElasticaTable() {
  // 2.5 mrad steps: linear interpolation of the smooth ratios is far below the
  // approximation ranges tested in rod_test.cc; built in about 30 ms.
  static const ElasticaTable table(0.8, 320);
  return table;
}

namespace {

MeasurementModel::Parameters ModelParameters(const config::RodConfig& rod,
                                             const config::TipConfig& tip,
                                             const config::ModelEffects& effects,
                                             const RodStatics::Options& options) {
  std::string error;
  FEELER_CHECK(rod.IsValid(&error) && EffectiveEI(rod, effects) > 0)
      << "RodStatics: invalid rod config: " << error;
  MeasurementModel::Parameters p;
  p.length_m = rod.length_m;
  p.EI_N_m2 = EffectiveEI(rod, effects);
  p.tip_radius_m = effects.tip_sphere_radius.enabled ? tip.radius_m : 0.0;
  p.rod_radius_m = 0.5 * rod.diameter_m;
  using Chord = MeasurementModel::Chord;
  p.chord =
      !effects.large_deflection.enabled ? Chord::kNominal
      : options.large_deflection_model == RodStatics::LargeDeflectionModel::kElastica
          ? Chord::kElastica
          : Chord::kQuadratic;
  return p;
}

}  // namespace

RodStatics::RodStatics(const config::RodConfig& rod, const config::TipConfig& tip,
                       const config::ModelEffects& effects, const Options& options)
    : length_m_(rod.length_m),
      EI_(EffectiveEI(rod, effects)),
      tip_radius_m_(effects.tip_sphere_radius.enabled ? tip.radius_m : 0.0),
      large_deflection_(effects.large_deflection.enabled),
      options_(options),
      // Built (once per process) only when a rod uses it.
      table_(large_deflection_ &&
                     options.large_deflection_model == LargeDeflectionModel::kElastica
                 ? &SharedElasticaTable()
                 : nullptr),
      // Checks the rod config (programmer error: it is validated when loaded).
      model_(ModelParameters(rod, tip, effects, options), table_) {}

double RodStatics::MomentFromDeflection(double psi) const {
  if (large_deflection_ &&
      options_.large_deflection_model == LargeDeflectionModel::kElastica) {
    return table_->MomentRatio(psi) * EI_ / length_m_;
  }
  return stiffness() * psi;
}

double RodStatics::DeflectionFromMoment(double moment) const {
  if (table_ != nullptr)
    return table_->ChordAngleFromMomentRatio(moment * length_m_ / EI_);
  return moment / stiffness();
}

double RodStatics::ContactMoment(double delta_theta, double contact_distance) const {
  if (!(contact_distance > 0)) return std::numeric_limits<double>::quiet_NaN();
  return 3.0 * EI_ * delta_theta / contact_distance;
}

double RodStatics::ContactDistanceFromSlope(double moment_slope) const {
  if (!(moment_slope > 0)) return std::numeric_limits<double>::quiet_NaN();
  return 3.0 * EI_ / moment_slope;
}

Eigen::Vector3d RodStatics::TipPositionInW(const Eigen::Isometry3d& X_WB,
                                           const Eigen::Vector3d& p_BA, double theta,
                                           double psi) const {
  return model_.TipPositionInW(Eigen::Matrix3d(X_WB.linear()),
                               Eigen::Vector3d(X_WB.translation()), p_BA, theta, psi);
}

Eigen::Vector3d RodStatics::WallPoint(const Eigen::Vector3d& p_WT,
                                      const Eigen::Vector3d& n_W) const {
  const double n = n_W.norm();
  if (!(n > 0)) return p_WT;
  return p_WT - tip_radius_m_ * n_W / n;
}

}  // namespace feeler::model
