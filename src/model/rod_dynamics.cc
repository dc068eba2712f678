#include "feeler/model/rod_dynamics.h"

#include <cmath>

#include "feeler/model/quadrature.h"

namespace feeler::model {
namespace {

// The base motion at time t after `base`, at constant accelerations.
RodBaseMotion Extrapolate(const RodBaseMotion& base, double t) {
  RodBaseMotion b = base;
  b.angle =
      base.angle + base.angular_velocity * t + 0.5 * base.angular_acceleration * t * t;
  b.angular_velocity = base.angular_velocity + base.angular_acceleration * t;
  b.v_WA = base.v_WA + base.a_WA * t;
  return b;
}

}  // namespace

RodBaseMotion MakeRodBaseMotion(double yaw, const Eigen::Vector3d& nu,
                                const Eigen::Vector3d& nu_dot,
                                const Eigen::Vector3d& p_BA, double theta,
                                double theta_dot, double theta_ddot) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  const double u = nu.x(), v = nu.y(), r = nu.z();
  const double hx = p_BA.x(), hy = p_BA.y();
  const Eigen::Vector2d v_B(u - r * hy, v + r * hx);
  const Eigen::Vector2d a_B(nu_dot.x() - r * v - nu_dot.z() * hy - r * r * hx,
                            nu_dot.y() + r * u + nu_dot.z() * hx - r * r * hy);
  RodBaseMotion b;
  b.angle = yaw + theta;
  b.angular_velocity = r + theta_dot;
  b.angular_acceleration = nu_dot.z() + theta_ddot;
  b.v_WA = Eigen::Vector2d(c * v_B.x() - s * v_B.y(), s * v_B.x() + c * v_B.y());
  b.a_WA = Eigen::Vector2d(c * a_B.x() - s * a_B.y(), s * a_B.x() + c * a_B.y());
  return b;
}

Eigen::Vector2d FreeRodBaseForce(double gamma_N_m, double psi_rad, double length_m) {
  const double f = gamma_N_m / length_m;
  return Eigen::Vector2d(-f * std::sin(psi_rad), f * std::cos(psi_rad));
}

RodDynamics::RodDynamics(const config::RodConfig& rod, const config::TipConfig& tip,
                         const config::ModelEffects& effects, double fluid_density_kg_m3,
                         const RodStatics::Options& statics_options)
    : statics_(rod, tip, effects, statics_options),
      masses_(ComputeRodMass(rod, tip, effects, fluid_density_kg_m3)),
      length_m_(rod.length_m) {
  inertia_ = masses_.lumped_mass_kg * length_m_ * length_m_;
  omega_n_ = std::sqrt(statics_.stiffness() / inertia_);
  damping_ = 2.0 * rod.damping_ratio * omega_n_ * inertia_;
  drag_ = effects.quadratic_drag.enabled;
  rod_drag_k_ = 0.5 * fluid_density_kg_m3 * rod.drag_coefficient * rod.diameter_m;
  sphere_drag_k_ = 0.5 * fluid_density_kg_m3 * tip.drag_coefficient * M_PI *
                   tip.radius_m * tip.radius_m;
  double x[6], w[6];
  GaussLegendre(6, x, w);
  for (int i = 0; i < 6; ++i) {
    gl_r_[i] = 0.5 * length_m_ * (x[i] + 1.0);
    gl_w_[i] = 0.5 * length_m_ * w[i];
  }
}

double RodDynamics::DragMoment(const RodBaseMotion& base, double psi,
                               double psi_dot) const {
  if (!drag_) return 0.0;
  const double chord = base.angle + psi;
  const Eigen::Vector2d e_perp(-std::sin(chord), std::cos(chord));
  const double rate = base.angular_velocity + psi_dot;
  const double v_base = e_perp.dot(base.v_WA);
  double tau = 0.0;
  for (int i = 0; i < 6; ++i) {
    const double vp = v_base + gl_r_[i] * rate;
    tau -= gl_w_[i] * rod_drag_k_ * std::abs(vp) * vp * gl_r_[i];
  }
  const Eigen::Vector2d v_s = base.v_WA + length_m_ * rate * e_perp;
  tau -= length_m_ * sphere_drag_k_ * v_s.norm() * e_perp.dot(v_s);
  return tau;
}

double RodDynamics::InertialMoment(const RodBaseMotion& base, double psi) const {
  const double chord = base.angle + psi;
  const Eigen::Vector2d e_perp(-std::sin(chord), std::cos(chord));
  return -masses_.lumped_mass_kg * length_m_ * e_perp.dot(base.a_WA);
}

double RodDynamics::ChordAngleAcceleration(const RodBaseMotion& base, double psi,
                                           double psi_dot) const {
  return (-statics_.MomentFromDeflection(psi) + DragMoment(base, psi, psi_dot) +
          InertialMoment(base, psi) - damping_ * psi_dot) /
         inertia_;
}

double RodDynamics::FreeDeflectionAcceleration(const RodBaseMotion& base, double psi,
                                               double psi_dot) const {
  return ChordAngleAcceleration(base, psi, psi_dot) - base.angular_acceleration;
}

double RodDynamics::ContactForce(const RodBaseMotion& base, double psi, double psi_dot,
                                 double psi_ddot) const {
  const double chord_ddot = base.angular_acceleration + psi_ddot;
  return (inertia_ * chord_ddot + statics_.MomentFromDeflection(psi) -
          DragMoment(base, psi, psi_dot) - InertialMoment(base, psi) +
          damping_ * psi_dot) /
         length_m_;
}

void RodDynamics::Step(double dt, const RodBaseMotion& base) {
  if (!(dt > 0)) return;
  const double p0 = psi_, v0 = psi_dot_;
  const RodBaseMotion b_half = Extrapolate(base, 0.5 * dt);
  const RodBaseMotion b_end = Extrapolate(base, dt);
  const double a1 = FreeDeflectionAcceleration(base, p0, v0);
  const double p2 = p0 + 0.5 * dt * v0, v2 = v0 + 0.5 * dt * a1;
  const double a2 = FreeDeflectionAcceleration(b_half, p2, v2);
  const double p3 = p0 + 0.5 * dt * v2, v3 = v0 + 0.5 * dt * a2;
  const double a3 = FreeDeflectionAcceleration(b_half, p3, v3);
  const double p4 = p0 + dt * v3, v4 = v0 + dt * a3;
  const double a4 = FreeDeflectionAcceleration(b_end, p4, v4);
  psi_ = p0 + dt / 6.0 * (v0 + 2 * v2 + 2 * v3 + v4);
  psi_dot_ = v0 + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4);
}

}  // namespace feeler::model
