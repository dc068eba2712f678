#include "feeler/model/motor.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

namespace feeler::model {
namespace {

using config::ModelEffects;
using config::MotorConfig;

// Closed-form unit-step response of (b1 s + b0)/(s² + a1 s + a0), under- or
// overdamped (an independent derivation: partial fractions of Y(s) = G(s)/s).
double AnalyticStep(const MotorConfig& m, bool with_zero, double t) {
  const double s = m.a1 / 2, disc = m.a0 - s * s;
  double step_part, impulse_part;  // responses of 1/(s²+a1 s+a0) to step, impulse
  if (disc > 0) {
    const double wd = std::sqrt(disc);
    step_part =
        (1 - std::exp(-s * t) * (std::cos(wd * t) + s / wd * std::sin(wd * t))) / m.a0;
    impulse_part = std::exp(-s * t) * std::sin(wd * t) / wd;
  } else {
    const double q = std::sqrt(-disc), p1 = -s + q, p2 = -s - q;  // real poles
    step_part = (1 + (p2 * std::exp(p1 * t) - p1 * std::exp(p2 * t)) / (p1 - p2)) / m.a0;
    impulse_part = (std::exp(p1 * t) - std::exp(p2 * t)) / (p1 - p2);
  }
  return m.b0 * step_part + (with_zero ? m.b1 * impulse_part : 0.0);
}

MotorConfig Unsaturated(bool use_zero) {
  MotorConfig m;
  m.use_zero = use_zero;
  m.velocity_limit_rad_s = 1e9;
  m.steady_state_ratio = 1.0;
  return m;
}

TEST(MotorModel, SimplifiedStepResponseMatchesClosedForm) {
  // ZOH is exact for a held input: the samples match the continuous response
  // to round-off (1e-12 of the step) at 1 kHz and at an odd step of 3.7 ms.
  for (double dt : {1e-3, 3.7e-3}) {
    const MotorConfig m = Unsaturated(false);
    MotorModel motor(m, ModelEffects::Nominal(), dt);
    motor.Reset(0.0);
    for (int k = 1; k <= 1000; ++k) {
      const double y = motor.Step(0.2);
      ASSERT_NEAR(y, 0.2 * AnalyticStep(m, false, k * dt), 1e-12) << k;
    }
    EXPECT_NEAR(motor.theta(), 0.2, 1e-9);
  }
}

TEST(MotorModel, FullStepResponseUndershootsFromTheZero) {
  const MotorConfig m = Unsaturated(true);
  MotorModel motor(m, ModelEffects::Nominal(), 1e-3);
  motor.Reset(0.0);
  double lowest = 0.0;
  for (int k = 1; k <= 300; ++k) {
    const double y = motor.Step(0.2);
    ASSERT_NEAR(y, 0.2 * AnalyticStep(m, true, k * 1e-3), 1e-12) << k;
    if (k <= 20) lowest = std::min(lowest, y);
  }
  // The non-minimum-phase zero (b1 = −8.13) starts the response the wrong
  // way: initial slope 0.2·b1 = −1.6 rad/s, undershoot ≈ −1.2 mrad at ~2 ms
  // (analytic minimum); the simplified model never goes below 0.
  EXPECT_LT(lowest, -1e-3);
  EXPECT_LT(motor.Step(0.2), 0.2 * 1.01);
  MotorModel simple(Unsaturated(false), ModelEffects::Nominal(), 1e-3);
  for (int k = 1; k <= 20; ++k) EXPECT_GE(simple.Step(0.2), 0.0);
}

TEST(MotorModel, OverdampedStepResponseMatchesClosedForm) {
  MotorConfig m = Unsaturated(true);
  m.a1 = 120.0;  // ζ = 1.5
  MotorModel motor(m, ModelEffects::Nominal(), 1e-3);
  for (int k = 1; k <= 300; ++k)
    ASSERT_NEAR(motor.Step(1.0), AnalyticStep(m, true, k * 1e-3), 1e-12) << k;
}

TEST(MotorModel, HoldsTheSteadyStateShortfall) {
  MotorConfig m;  // ratio 0.985, velocity limit 6 rad/s
  MotorModel motor(m, ModelEffects::Nominal(), 1e-3);
  for (int k = 0; k < 2000; ++k) motor.Step(0.3);
  EXPECT_NEAR(motor.theta(), 0.985 * 0.3, 1e-9);
  EXPECT_NEAR(motor.theta_dot(), 0.0, 1e-9);
  motor.Reset(0.1);
  EXPECT_NEAR(motor.Step(0.1 / 0.985), 0.1, 1e-12);  // Reset is an equilibrium
}

// A sweep at a constant rate (a ramp reference, unsaturated, with the zero):
// past the transient (poles at −34 ± 21i 1/s: gone after 0.5 s) θ̇ is the rate
// and θ̈ is 0 on average; without the zero's b1 u̇ term θ̈ would read
// −b1 u̇ = 8.1 rad/s² here. At the sample instants the held (ZOH) input leaves
// a ripple of O(b1 Δu / dt) on θ̈ around 0 (measured ±0.11 rad/s² at dt =
// 0.1 ms), hence a bound of 0.5 on the mean over the last second and 1e-3 rad/s
// on θ̇. θ̈ also agrees with the second difference of θ over the whole run,
// transient included, to 2 % of its peak.
TEST(MotorModel, AccelerationOfARampIsZeroAndMatchesTheSecondDifference) {
  const MotorConfig m = Unsaturated(true);
  const double dt = 1e-4, rate = 1.0;
  MotorModel motor(m, ModelEffects::Nominal(), dt);
  double y_mm = 0.0, y_m = 0.0, acc_m = 0.0, max_dev = 0.0, max_acc = 0.0;
  double acc_sum = 0.0;
  int acc_n = 0;
  for (int k = 1; k <= 20000; ++k) {  // 2 s
    const double y = motor.Step(rate * k * dt);
    if (k >= 3) {
      const double second_difference = (y - 2 * y_m + y_mm) / (dt * dt);
      max_dev = std::max(max_dev, std::abs(second_difference - acc_m));
    }
    max_acc = std::max(max_acc, std::abs(motor.theta_ddot()));
    if (k > 10000) {
      acc_sum += motor.theta_ddot();
      ++acc_n;
    }
    acc_m = motor.theta_ddot();
    y_mm = y_m;
    y_m = y;
  }
  EXPECT_NEAR(motor.theta_dot(), rate, 1e-3);
  EXPECT_NEAR(acc_sum / acc_n, 0.0, 0.5);
  EXPECT_LT(max_dev, 2e-2 * max_acc);
}

TEST(MotorModel, VelocityLimitGivesARamp) {
  // A 2 rad step would reach ~50 rad/s unsaturated; limited to 6 rad/s the
  // servo ramps: between 0.5 and 1.5 rad the average rate is the limit. The
  // clamp acts on the Gp velocity b0 x₂; the zero's term b1 ẋ₂ adds up to
  // ~2 % while the servo brakes at the end of the ramp: 3 % bound.
  MotorConfig m;
  MotorModel motor(m, ModelEffects::Nominal(), 1e-3);
  double t_a = -1, t_b = -1, max_rate = 0;
  double prev = 0.0;
  for (int k = 1; k <= 1000; ++k) {
    const double y = motor.Step(2.0);
    max_rate = std::max(max_rate, (y - prev) / 1e-3);
    prev = y;
    if (t_a < 0 && y > 0.5) t_a = k * 1e-3;
    if (t_b < 0 && y > 1.5) t_b = k * 1e-3;
  }
  ASSERT_GT(t_b, t_a);
  EXPECT_NEAR(1.0 / (t_b - t_a), 6.0, 0.06);
  EXPECT_LT(max_rate, 6.0 * 1.03);
  EXPECT_NEAR(motor.theta(), 0.985 * 2.0, 1e-6);
}

TEST(MotorModel, BacklashLagsTheOutputOnReversal) {
  // Dead band b = 0.00436 rad: going up the output trails by b/2; after the
  // reversal it stays put until the servo has crossed the band, then trails
  // by b/2 on the other side.
  ModelEffects e = ModelEffects::Nominal();
  e.motor_backlash.enabled = true;
  const double b = e.motor_backlash.value;
  MotorModel motor(Unsaturated(false), e, 1e-3);
  // Slow ramp up: the output trails by b/2.
  for (int k = 1; k <= 1000; ++k) motor.Step(1e-4 * k);
  EXPECT_NEAR(motor.output_angle(), motor.theta() - b / 2, 1e-12);
  // Hold: the servo overshoots slightly (ζ = 0.85) and comes back inside the
  // band, the output stays where it was last pushed.
  double peak = motor.theta();
  for (int k = 0; k < 1000; ++k) {
    motor.Step(0.1);
    peak = std::max(peak, motor.theta());
  }
  EXPECT_NEAR(motor.output_angle(), peak - b / 2, 1e-12);
  EXPECT_EQ(motor.output_velocity(), 0.0);
  EXPECT_GT(motor.output_angle(), motor.theta() - b / 2);
  // Ramp down: never more than b/2 apart, the output never rises, and at the
  // end it leads by b/2 on the other side.
  double previous = motor.output_angle();
  for (int k = 1; k <= 1000; ++k) {
    motor.Step(0.1 - 1e-4 * k);
    ASSERT_LE(std::abs(motor.theta() - motor.output_angle()), b / 2 + 1e-15);
    ASSERT_LE(motor.output_angle(), previous);
    ASSERT_LE(motor.output_velocity(), 0.0);
    previous = motor.output_angle();
  }
  EXPECT_NEAR(motor.output_angle(), motor.theta() + b / 2, 1e-12);
  // Off: the output is the servo angle.
  MotorModel plain(Unsaturated(false), ModelEffects::Nominal(), 1e-3);
  plain.Step(0.1);
  EXPECT_EQ(plain.output_angle(), plain.theta());
}

}  // namespace
}  // namespace feeler::model
