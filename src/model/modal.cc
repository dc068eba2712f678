#include "feeler/model/modal.h"

#include <algorithm>
#include <cmath>

#include "feeler/common/check.h"
#include "feeler/model/quadrature.h"

namespace feeler::model {
double FrequencyEquation(double x, double mu) {
  return 1.0 / std::cosh(x) + std::cos(x) +
         mu * x * (std::cos(x) * std::tanh(x) - std::sin(x));
}

std::vector<double> FrequencyEquationRoots(double mu, int n) {
  FEELER_CHECK(n >= 1) << "FrequencyEquationRoots: n must be >= 1";
  FEELER_CHECK(mu >= 0) << "FrequencyEquationRoots: mu must be >= 0";
  std::vector<double> roots;
  const double step = 0.01;
  double a = 1e-6, fa = FrequencyEquation(a, mu);
  while (static_cast<int>(roots.size()) < n) {
    const double b = a + step;
    const double fb = FrequencyEquation(b, mu);
    if ((fa < 0) != (fb < 0)) {
      double lo = a, hi = b, flo = fa;
      for (int i = 0; i < 200 && hi - lo > 4e-16 * hi; ++i) {
        const double mid = 0.5 * (lo + hi);
        const double fm = FrequencyEquation(mid, mu);
        if ((fm < 0) == (flo < 0)) {
          lo = mid;
          flo = fm;
        } else {
          hi = mid;
        }
      }
      roots.push_back(0.5 * (lo + hi));
    }
    a = b;
    fa = fb;
  }
  return roots;
}

ModalRodDynamics::ModalRodDynamics(const config::RodConfig& rod,
                                   const config::TipConfig& tip,
                                   const config::ModelEffects& effects,
                                   double fluid_density_kg_m3, int num_modes)
    : n_(num_modes),
      length_m_(rod.length_m),
      EI_(EffectiveEI(rod, effects)),
      masses_(ComputeRodMass(rod, tip, effects, fluid_density_kg_m3)),
      zeta_(rod.damping_ratio),
      drag_(effects.quadratic_drag.enabled) {
  FEELER_CHECK(n_ >= 1 && n_ <= kMaxModes)
      << "ModalRodDynamics: num_modes must be in [1, " << kMaxModes << "]";
  FEELER_CHECK(EI_ > 0 && length_m_ > 0) << "ModalRodDynamics: EI and L must be > 0";
  const double L = length_m_;
  const double rhoA = masses_.mass_per_length_kg_m;
  const double M = masses_.tip_mass_kg;
  mu_ = M / (rhoA * L);
  rod_drag_k_ = 0.5 * fluid_density_kg_m3 * rod.drag_coefficient * rod.diameter_m;
  sphere_drag_k_ = 0.5 * fluid_density_kg_m3 * tip.drag_coefficient * M_PI *
                   tip.radius_m * tip.radius_m;
  double gx[kPoints], gw[kPoints];
  GaussLegendre(kPoints, gx, gw);
  for (int k = 0; k < kPoints; ++k) {
    x_[k] = 0.5 * L * (gx[k] + 1.0);
    w_[k] = 0.5 * L * gw[k];
  }
  const std::vector<double> roots = FrequencyEquationRoots(mu_, n_);
  const double base_rate = std::sqrt(EI_ / (rhoA * L * L * L * L));
  for (int i = 0; i < n_; ++i) {
    const double bl = roots[i];
    beta_L_[i] = bl;
    beta_[i] = bl / L;
    omega_[i] = bl * bl * base_rate;
    // σ = (cosh + cos)/(sinh + sin), both scaled by 2 e^{−βL}.
    const double e = std::exp(-bl), e2 = e * e;
    const double num = 1.0 + e2 + 2.0 * std::cos(bl) * e;
    const double den = 1.0 - e2 + 2.0 * std::sin(bl) * e;
    sigma_[i] = num / den;
    epsilon_[i] = (-2.0 * e2 + 2.0 * (std::sin(bl) - std::cos(bl)) * e) / den;
    scale_[i] = 1.0;
    // Mass normalisation.
    double m = 0.0;
    for (int k = 0; k < kPoints; ++k) {
      const double p = Shape(i, x_[k], 0);
      m += w_[k] * rhoA * p * p;
    }
    const double pt = Shape(i, L, 0);
    m += M * pt * pt;
    scale_[i] = 1.0 / std::sqrt(m);
    for (int k = 0; k < kPoints; ++k) phi_at_x_[i][k] = Shape(i, x_[k], 0);
    phi_tip_[i] = Shape(i, L, 0);
  }
  Reset();
}

double ModalRodDynamics::Shape(int i, double x, int derivative) const {
  const double b = beta_[i], bx = b * x;
  const double em = std::exp(-bx), sh = std::sinh(bx), ch = std::cosh(bx);
  const double c = std::cos(bx), s = std::sin(bx);
  const double sg = sigma_[i], ep = epsilon_[i];
  double v = 0.0;
  switch (derivative) {
    case 0:
      v = em + ep * sh - c + sg * s;
      break;
    case 1:
      v = b * (-em + ep * ch + s + sg * c);
      break;
    case 2:
      v = b * b * (em + ep * sh + c - sg * s);
      break;
    default:
      v = b * b * b * (-em + ep * ch - s - sg * c);
      break;
  }
  return scale_[i] * v;
}

void ModalRodDynamics::Reset() {
  q_.fill(0.0);
  q_dot_.fill(0.0);
  constraint_force_ = 0.0;
}

void ModalRodDynamics::SetStaticTipLoad(double force) {
  Reset();
  for (int i = 0; i < n_; ++i) q_[i] = force * phi_tip_[i] / (omega_[i] * omega_[i]);
}

double ModalRodDynamics::Deflection(double x) const {
  double y = 0.0;
  for (int i = 0; i < n_; ++i) y += q_[i] * Shape(i, x, 0);
  return y;
}

double ModalRodDynamics::DeflectionRate(double x) const {
  double y = 0.0;
  for (int i = 0; i < n_; ++i) y += q_dot_[i] * Shape(i, x, 0);
  return y;
}

double ModalRodDynamics::ChordAngle() const {
  double y = 0.0;
  for (int i = 0; i < n_; ++i) y += q_[i] * phi_tip_[i];
  return std::atan2(y, length_m_);
}

double ModalRodDynamics::BaseMoment() const {
  double m = 0.0;
  for (int i = 0; i < n_; ++i) m += q_[i] * 2.0 * beta_[i] * beta_[i] * scale_[i];
  return EI_ * m;
}

void ModalRodDynamics::Forces(const RodBaseMotion& base, double* Q) const {
  const double rhoA = masses_.mass_per_length_kg_m;
  const double M = masses_.tip_mass_kg;
  const Eigen::Vector2d e_perp(-std::sin(base.angle), std::cos(base.angle));
  const Eigen::Vector2d e_par(std::cos(base.angle), std::sin(base.angle));
  const double a_perp = e_perp.dot(base.a_WA);
  const double v_perp0 = e_perp.dot(base.v_WA);
  for (int i = 0; i < n_; ++i) Q[i] = 0.0;
  for (int k = 0; k < kPoints; ++k) {
    double f = -rhoA * (a_perp + x_[k] * base.angular_acceleration);
    if (drag_) {
      double ydot = 0.0;
      for (int i = 0; i < n_; ++i) ydot += q_dot_[i] * phi_at_x_[i][k];
      const double vp = v_perp0 + x_[k] * base.angular_velocity + ydot;
      f -= rod_drag_k_ * std::abs(vp) * vp;
    }
    for (int i = 0; i < n_; ++i) Q[i] += w_[k] * f * phi_at_x_[i][k];
  }
  double f_tip = -M * (a_perp + length_m_ * base.angular_acceleration);
  if (drag_) {
    double ydot = 0.0;
    for (int i = 0; i < n_; ++i) ydot += q_dot_[i] * phi_tip_[i];
    const double vp = v_perp0 + length_m_ * base.angular_velocity + ydot;
    const double va = e_par.dot(base.v_WA);
    f_tip -= sphere_drag_k_ * std::sqrt(vp * vp + va * va) * vp;
  }
  for (int i = 0; i < n_; ++i) Q[i] += f_tip * phi_tip_[i];
}

void ModalRodDynamics::Step(double dt, const RodBaseMotion& base) {
  constraint_force_ = 0.0;
  if (!(dt > 0)) return;
  // Forcing at mid-step base motion (constant accelerations).
  RodBaseMotion mid = base;
  mid.angle += 0.5 * dt * base.angular_velocity;
  mid.angular_velocity += 0.5 * dt * base.angular_acceleration;
  mid.v_WA += 0.5 * dt * base.a_WA;
  double Q[kMaxModes];
  Forces(mid, Q);
  for (int i = 0; i < n_; ++i) {
    const double w = omega_[i], z = zeta_;
    const double wd = w * std::sqrt(1.0 - z * z);
    const double qp = Q[i] / (w * w);
    const double e0 = q_[i] - qp, ed0 = q_dot_[i];
    const double decay = std::exp(-z * w * dt);
    const double c = std::cos(wd * dt), s = std::sin(wd * dt);
    q_[i] = qp + decay * (e0 * c + (ed0 + z * w * e0) / wd * s);
    q_dot_[i] = decay * (ed0 * c - (z * w * ed0 + w * w * e0) / wd * s);
  }
}

void ModalRodDynamics::StepConstrained(double dt, const RodBaseMotion& base, double a,
                                       double y_a, double y_a_dot) {
  if (!(dt > 0)) return;
  Step(dt, base);
  a = std::clamp(a, 1e-6 * length_m_, length_m_);
  double phi[kMaxModes];
  double norm2 = 0.0, y = 0.0, ydot = 0.0;
  for (int i = 0; i < n_; ++i) {
    phi[i] = Shape(i, a, 0);
    norm2 += phi[i] * phi[i];
    y += q_[i] * phi[i];
    ydot += q_dot_[i] * phi[i];
  }
  if (!(norm2 > 0)) return;
  const double dy = (y_a - y) / norm2;
  const double dv = (y_a_dot - ydot) / norm2;
  for (int i = 0; i < n_; ++i) {
    q_[i] += dy * phi[i];
    q_dot_[i] += dv * phi[i];
  }
  constraint_force_ = dv / dt;
}

}  // namespace feeler::model
