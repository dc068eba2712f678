// The simulator's motor-1 reference θ*(t) (src-private to sim): the scenario's
// motor pattern (sweep, hold with ψ* regulation, fixed, chirp, APRBS).
#pragma once

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

#include "feeler/ident/excitation.h"
#include "feeler/sim/scenario.h"

namespace feeler::sim {

// Motor-1 reference generator.
class MotorReference {
 public:
  MotorReference(const MotorPattern& p, double start_s, double duration_s)
      : p_(p), start_s_(start_s) {
    if (p.type == "chirp") {
      ident::ChirpOptions o;
      o.sweep = p.chirp_sweep == "linear" ? ident::ChirpOptions::Sweep::kLinear
                                          : ident::ChirpOptions::Sweep::kLogarithmic;
      o.amplitude_rad = p.chirp_amplitude_rad;
      o.start_hz = p.chirp_start_hz;
      o.end_hz = p.chirp_end_hz;
      o.duration_s = std::max(0.1, duration_s - start_s - 0.5);
      o.offset_rad = p.offset_rad;
      std::string e;
      auto c = ident::Chirp::Create(o, &e);
      if (c) chirp_ = std::make_unique<ident::Chirp>(*c);
      error_ = e;
    } else if (p.type == "aprbs") {
      ident::AprbsOptions o;
      o.min_level_rad = p.aprbs_min_level_rad + p.offset_rad;
      o.max_level_rad = p.aprbs_max_level_rad + p.offset_rad;
      o.min_hold_s = p.aprbs_min_hold_s;
      o.max_hold_s = p.aprbs_max_hold_s;
      o.duration_s = std::max(0.1, duration_s - start_s);
      std::string e;
      auto a = ident::Aprbs::Create(o, &e);
      if (a) aprbs_ = std::make_unique<ident::Aprbs>(*a);
      error_ = e;
    }
    theta_ = InitialAngle();
  }
  const std::string& error() const { return error_; }

  double InitialAngle() const {
    if (p_.type == "sweep" || p_.type == "hold") return p_.max_angle_rad;
    if (p_.type == "fixed") return p_.fixed_angle_rad;
    return p_.offset_rad;
  }

  // θ* at time t; `psi_measured` feeds the hold regulator.
  double Value(double t, double dt, double psi_measured) {
    const double tau = t - start_s_;
    if (tau < 0) return InitialAngle();
    if (p_.type == "fixed") return p_.fixed_angle_rad;
    if (p_.type == "chirp") return chirp_ ? chirp_->Value(tau) : p_.offset_rad;
    if (p_.type == "aprbs") return aprbs_ ? aprbs_->Value(tau) : p_.offset_rad;
    const double span = p_.max_angle_rad - p_.min_angle_rad;
    if (p_.type == "sweep") {
      // Triangle from max down to min and back, at speed.
      const double period = 2.0 * span / p_.speed_rad_s;
      const double ph = std::fmod(tau, period) / period;
      return ph < 0.5 ? p_.max_angle_rad - 2.0 * ph * span
                      : p_.min_angle_rad + (2.0 * ph - 1.0) * span;
    }
    // hold: approach towards min until touching, then regulate |ψ|.
    if (!holding_ && std::abs(psi_measured) > 0.5 * std::abs(p_.psi_target_rad))
      holding_ = true;
    if (!holding_) {
      theta_ = std::max(p_.min_angle_rad, theta_ - p_.speed_rad_s * dt);
    } else {
      const double err = std::abs(p_.psi_target_rad) - std::abs(psi_measured);
      const double rate =
          std::clamp(p_.hold_gain_per_s * err, -p_.speed_rad_s, p_.speed_rad_s);
      theta_ = std::clamp(theta_ - rate * dt, p_.min_angle_rad, p_.max_angle_rad);
    }
    return theta_;
  }

 private:
  MotorPattern p_;
  double start_s_;
  std::unique_ptr<ident::Chirp> chirp_;
  std::unique_ptr<ident::Aprbs> aprbs_;
  std::string error_;
  double theta_ = 0.0;
  bool holding_ = false;
};

}  // namespace feeler::sim
