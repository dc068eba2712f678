// The position-controlled servo (SYSTEM.md §5) and the encoder conversions.
//
// Linear part: the identified closed loop θ*/θ,
//   G(s)  = (b1 s + b0) / (s² + a1 s + a0)   (MotorConfig::use_zero = true;
//                                             b1 < 0: non-minimum-phase zero)
//   Gp(s) = b0 / (s² + a1 s + a0)            (use_zero = false),
// in controllable canonical form ẋ = A x + B u, θ = C x, with
// A = [0 1; −a0 −a1], B = [0; 1], C = [b0 b1] (Gp: [b0 0]), discretised exactly
// by zero-order hold: [Ad Bd; 0 1] = exp([A B; 0 0] dt) (Eigen's matrix
// exponential). The input is u = steady_state_ratio · (a0/b0) · θ*, so that
// a held reference ends at θ = steady_state_ratio · θ* (the servo's 1–2 %
// shortfall).
//
// Velocity limit: the servo's velocity loop saturates. θ̇_p = b0 x₂ (the
// velocity of the Gp part; for Gp exactly θ̇) is clamped to
// ±velocity_limit_rad_s after each step and x₁ re-integrated with the clamped
// rate (trapezoid); with the zero the output rate differs from the clamped
// one by the b1 term (small).
//
// Backlash (ModelEffects::motor_backlash, value = total dead band, rad): the
// encoder reads the servo angle θ; the antenna base follows it through a play
// of that width (output_angle(): it moves only when θ pushes it at one side of
// the band). Off: output_angle() == theta().
//
// Step at a fixed dt (s) given at construction (any dt > 0; exact ZOH). Step()
// neither allocates nor throws.
#pragma once

#include <Eigen/Core>

#include "feeler/config/system_config.h"

namespace feeler::model {

// Encoder ticks ↔ angle and the encoder's quantisation: sensors/encoder.h.

class MotorModel {
 public:
  /// dt: the step (s, > 0; aborts otherwise — programmer error).
  MotorModel(const config::MotorConfig& motor, const config::ModelEffects& effects,
             double dt);

  double dt() const { return dt_; }
  /// The discrete model x[k+1] = Ad x[k] + Bd u[k], θ = C x (+ D u, D = 0).
  const Eigen::Matrix2d& Ad() const { return Ad_; }
  const Eigen::Vector2d& Bd() const { return Bd_; }
  const Eigen::RowVector2d& C() const { return C_; }

  /// At rest at θ (rad), the reference held at θ / steady_state_ratio.
  void Reset(double theta);

  /// One step of dt with the reference θ* (rad) held over it; returns θ.
  double Step(double theta_reference);

  /// The servo (encoder) angle θ (rad), its rate (rad/s) and acceleration
  /// (rad/s²: C A ẋ with the input of the last step, plus the zero's C B u̇ =
  /// b1 u̇ with u̇ the input's slope over the last step, so that a constant-
  /// rate sweep has θ̈ = 0).
  double theta() const { return C_ * x_; }
  double theta_dot() const;
  double theta_ddot() const;
  /// The antenna base's angle after the backlash play (rad) and its rate
  /// (0 while inside the play).
  double output_angle() const { return output_angle_; }
  double output_velocity() const { return output_velocity_; }

 private:
  config::MotorConfig config_;
  double dt_;
  double input_gain_;  // u = input_gain_ θ*
  double backlash_;    // total play (rad), 0 if off
  Eigen::Matrix2d A_;
  Eigen::Vector2d B_;
  Eigen::Matrix2d Ad_;
  Eigen::Vector2d Bd_;
  Eigen::RowVector2d C_;
  Eigen::Vector2d x_ = Eigen::Vector2d::Zero();
  double u_ = 0.0;
  double u_dot_ = 0.0;  // (u[k] − u[k−1]) / dt
  double output_angle_ = 0.0;
  double output_velocity_ = 0.0;
};

}  // namespace feeler::model
