#include "feeler/model/motor.h"

#include <algorithm>
#include <cmath>
#include <unsupported/Eigen/MatrixFunctions>

#include "feeler/common/check.h"

namespace feeler::model {

MotorModel::MotorModel(const config::MotorConfig& motor,
                       const config::ModelEffects& effects, double dt)
    : config_(motor), dt_(dt) {
  FEELER_CHECK(dt > 0 && motor.a0 > 0 && motor.b0 != 0)
      << "MotorModel: need dt > 0, a0 > 0, b0 != 0 (dt = " << dt << ")";
  A_ << 0.0, 1.0, -motor.a0, -motor.a1;
  B_ << 0.0, 1.0;
  C_ << motor.b0, motor.use_zero ? motor.b1 : 0.0;
  Eigen::Matrix3d aug = Eigen::Matrix3d::Zero();
  aug.topLeftCorner<2, 2>() = A_ * dt;
  aug.topRightCorner<2, 1>() = B_ * dt;
  const Eigen::Matrix3d e = aug.exp();
  Ad_ = e.topLeftCorner<2, 2>();
  Bd_ = e.topRightCorner<2, 1>();
  input_gain_ = motor.steady_state_ratio * motor.a0 / motor.b0;
  backlash_ = effects.motor_backlash.enabled ? effects.motor_backlash.value : 0.0;
  Reset(0.0);
}

void MotorModel::Reset(double theta) {
  // Equilibrium: x₂ = 0, a0 x₁ = u, θ = b0 x₁.
  x_ << theta / config_.b0, 0.0;
  u_ = config_.a0 * x_(0);
  u_dot_ = 0.0;
  output_angle_ = theta;
  output_velocity_ = 0.0;
}

double MotorModel::theta_dot() const { return C_ * (A_ * x_ + B_ * u_); }

double MotorModel::theta_ddot() const {
  const double cb = C_ * B_;
  return C_ * (A_ * (A_ * x_ + B_ * u_)) + cb * u_dot_;
}

double MotorModel::Step(double theta_reference) {
  const double u = input_gain_ * theta_reference;
  u_dot_ = (u - u_) / dt_;
  u_ = u;
  const Eigen::Vector2d prev = x_;
  x_ = Ad_ * x_ + Bd_ * u_;
  const double vmax = config_.velocity_limit_rad_s / std::abs(config_.b0);
  if (std::abs(x_(1)) > vmax) {
    x_(1) = std::copysign(vmax, x_(1));
    const double x2_prev = std::clamp(prev(1), -vmax, vmax);
    x_(0) = prev(0) + 0.5 * (x2_prev + x_(1)) * dt_;
  }
  const double th = theta();
  if (backlash_ > 0) {
    const double half = 0.5 * backlash_;
    output_velocity_ = 0.0;
    if (th - output_angle_ > half) {
      output_angle_ = th - half;
      output_velocity_ = std::max(theta_dot(), 0.0);
    } else if (th - output_angle_ < -half) {
      output_angle_ = th + half;
      output_velocity_ = std::min(theta_dot(), 0.0);
    }
  } else {
    output_angle_ = th;
    output_velocity_ = theta_dot();
  }
  return th;
}

}  // namespace feeler::model
