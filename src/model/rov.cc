#include "feeler/model/rov.h"

#include <Eigen/SVD>
#include <cmath>

#include "feeler/common/check.h"

namespace feeler::model {
namespace {

// η̇ = R(φ) ν.
Eigen::Vector3d EtaDot(double yaw, const Eigen::Vector3d& nu) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  return Eigen::Vector3d(c * nu(0) - s * nu(1), s * nu(0) + c * nu(1), nu(2));
}

}  // namespace

RovModel::RovModel(const config::RovConfig& rov, const config::JointConfig& joint)
    : config_(rov), p_BA_(joint.offset_m, 0.0, joint.height_m) {
  std::string error;
  FEELER_CHECK(config::ValidateStruct(rov, &error))
      << "RovModel: invalid config: " << error;
  mass_ << rov.mass_kg - rov.added_mass_x_kg, rov.mass_kg - rov.added_mass_y_kg,
      rov.inertia_zz_kg_m2 - rov.added_mass_yaw_kg_m2;
  FEELER_CHECK(mass_.minCoeff() > 0) << "RovModel: total mass/inertia must be > 0";
  linear_ << -rov.linear_damping_x, -rov.linear_damping_y, -rov.linear_damping_yaw;
  const double k = 0.5 * rov.water_density_kg_m3 * rov.drag_coefficient;
  quadratic_ << k * rov.area_x_m2, k * rov.area_y_m2, k * rov.area_yaw;
  Eigen::JacobiSVD<Eigen::Matrix<double, 6, 6>> svd(
      rov.thruster_allocation, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& sv = svd.singularValues();
  Eigen::Matrix<double, 6, 1> inv = Eigen::Matrix<double, 6, 1>::Zero();
  const double tol = 1e-9 * sv(0);
  for (int i = 0; i < 6; ++i) inv(i) = sv(i) > tol ? 1.0 / sv(i) : 0.0;
  allocation_pinv_ = svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose();
}

Eigen::Isometry3d RovModel::X_WB() const {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() << state_.eta(0), state_.eta(1), state_.z;
  X.linear() = (Eigen::AngleAxisd(state_.eta(2), Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(state_.pitch, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(state_.roll, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  return X;
}

Eigen::Vector3d RovModel::Damping(const Eigen::Vector3d& nu) const {
  return (linear_.array() + quadratic_.array() * nu.array().abs()) * nu.array();
}

Eigen::Vector3d RovModel::AntennaWrench(const RovInput& input) const {
  const Eigen::Vector3d& f = input.f_B_antenna;
  return Eigen::Vector3d(f(0), f(1),
                         input.m_z_antenna + p_BA_(0) * f(1) - p_BA_(1) * f(0));
}

Eigen::Vector3d RovModel::Acceleration(const Eigen::Vector3d& nu,
                                       const RovInput& input) const {
  return (input.tau + AntennaWrench(input) - Damping(nu)).cwiseQuotient(mass_);
}

void RovModel::Step(double dt, const RovInput& input) {
  if (!(dt > 0)) return;
  const Eigen::Vector3d eta0 = state_.eta, nu0 = state_.nu;
  const Eigen::Vector3d k1v = Acceleration(nu0, input);
  const Eigen::Vector3d k1e = EtaDot(eta0(2), nu0);
  const Eigen::Vector3d nu2 = nu0 + 0.5 * dt * k1v, eta2 = eta0 + 0.5 * dt * k1e;
  const Eigen::Vector3d k2v = Acceleration(nu2, input);
  const Eigen::Vector3d k2e = EtaDot(eta2(2), nu2);
  const Eigen::Vector3d nu3 = nu0 + 0.5 * dt * k2v, eta3 = eta0 + 0.5 * dt * k2e;
  const Eigen::Vector3d k3v = Acceleration(nu3, input);
  const Eigen::Vector3d k3e = EtaDot(eta3(2), nu3);
  const Eigen::Vector3d nu4 = nu0 + dt * k3v, eta4 = eta0 + dt * k3e;
  const Eigen::Vector3d k4v = Acceleration(nu4, input);
  const Eigen::Vector3d k4e = EtaDot(eta4(2), nu4);
  state_.nu = nu0 + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
  state_.eta = eta0 + dt / 6.0 * (k1e + 2 * k2e + 2 * k3e + k4e);
  nu_dot_ = k1v;
  // Heave: e = z − z_ref, ë + 2ω ė + ω² e = 0, critically damped, exactly:
  // e(t) = (e0 + (ė0 + ω e0) t) e^{−ωt}, ė(t) = (ė0 − ω (ė0 + ω e0) t) e^{−ωt}.
  const double w = 2.0 / config_.depth_time_constant_s;
  const double e0 = state_.z - input.z_reference, v0 = state_.z_dot;
  const double decay = std::exp(-w * dt), c = v0 + w * e0;
  const double e = (e0 + c * dt) * decay;
  state_.z_dot = (v0 - w * c * dt) * decay;
  state_.z = input.z_reference + e;
  z_ddot_ = -w * w * e - 2.0 * w * state_.z_dot;
}

RovModel::Vector6d RovModel::WrenchFromThrust(const Vector6d& thrust) const {
  return config_.thruster_allocation * thrust;
}

RovModel::Vector6d RovModel::AllocateThrust(const Vector6d& wrench) const {
  Vector6d t = allocation_pinv_ * wrench;
  const double peak = t.cwiseAbs().maxCoeff();
  if (peak > config_.max_thrust_n) t *= config_.max_thrust_n / peak;
  return t;
}

double RovModel::TerminalSurgeSpeed(double force) const {
  const double a = quadratic_(0), b = linear_(0), f = std::abs(force);
  const double u = a > 0 ? 2.0 * f / (b + std::sqrt(b * b + 4.0 * a * f)) : f / b;
  return std::copysign(u, force);
}

}  // namespace feeler::model
