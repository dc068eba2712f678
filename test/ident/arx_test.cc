#include "feeler/ident/arx.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "feeler/ident/excitation.h"
#include "feeler/ident/transfer_function.h"

namespace feeler::ident {
namespace {

constexpr double kTs = 1.0 / 77.0;

// The motor of SYSTEM.md §5 driven by an APRBS reference that is held between
// samples (the servo holds its last target): the sampled response is then
// exactly the ZOH discretisation, which for this second-order system is an
// ARX(2, 2, 1) model.
struct MotorLog {
  std::vector<double> u, y;
};
MotorLog SimulateMotor(double seconds, uint64_t seed) {
  AprbsOptions ao;
  ao.min_level_rad = -0.3;
  ao.max_level_rad = 0.3;
  ao.min_hold_s = 0.03;
  ao.max_hold_s = 0.4;
  ao.duration_s = seconds;
  ao.seed = seed;
  auto aprbs = Aprbs::Create(ao, nullptr);
  MotorLog log;
  std::vector<double> t;
  for (size_t k = 0; k * kTs <= seconds; ++k) {
    t.push_back(k * kTs);
    log.u.push_back(aprbs->Value(k * kTs));
  }
  TransferFunction g;
  g.numerator = Eigen::Vector2d(-8.13, 1597.0);
  g.denominator = Eigen::Vector3d(1.0, 68.11, 1597.0);
  // RK4 error with steps of Ts/64: (ω_n h)⁴ ≈ 1e-8 per step.
  log.y = g.SimulateHeld(t, log.u, kTs / 64);
  return log;
}

TEST(Arx, MotorApprbsNoiseFreeFitsAndRecoversTheContinuousPoles) {
  const auto log = SimulateMotor(120.0, 11);
  ArxResult r;
  std::string error;
  ASSERT_TRUE(FitArx(log.u, log.y, kTs, ArxOptions(), &r, &error)) << error;
  EXPECT_EQ(r.num_validation, static_cast<size_t>(std::floor(0.3 * log.u.size())));
  // The data are an exact ARX(2,2,1) up to RK4 error: near 100 %.
  EXPECT_GT(r.fit_validation_percent, 99.9);
  EXPECT_GT(r.fit_train_percent, 99.9);
  ASSERT_EQ(r.continuous_poles.size(), 2u);
  ASSERT_EQ(r.continuous_modes.size(), 1u);
  // G(s) poles: −34.055 ± 20.91j, ω_n = 39.96 rad/s, ζ = 0.852.
  EXPECT_NEAR(r.continuous_modes[0].natural_frequency_rad_s, std::sqrt(1597.0), 1e-3);
  EXPECT_NEAR(r.continuous_modes[0].damping_ratio, 68.11 / (2 * std::sqrt(1597.0)), 1e-4);
  EXPECT_NEAR(r.model.DcGain(), 1.0, 1e-6);
  EXPECT_TRUE(r.warnings.empty());
  std::cout << "ARX noise-free: fit train " << r.fit_train_percent << " %, validation "
            << r.fit_validation_percent << " %, poles " << r.continuous_poles[0] << " "
            << r.continuous_poles[1] << "\n";
}

TEST(Arx, EncoderQuantisationKeepsTheFitAbove95Percent) {
  auto log = SimulateMotor(120.0, 12);
  // θ measured in encoder ticks (2π/4096 rad) — the real measurement noise.
  const double q = 2 * M_PI / 4096;
  for (double& v : log.y) v = q * std::round(v / q);
  ArxResult r;
  std::string error;
  ASSERT_TRUE(FitArx(log.u, log.y, kTs, ArxOptions(), &r, &error)) << error;
  EXPECT_GT(r.fit_validation_percent, 95.0);
  ASSERT_EQ(r.continuous_modes.size(), 1u);
  // Equation-error bias from the quantisation noise: bound 5 % on ω_n and 10 % on ζ.
  EXPECT_NEAR(r.continuous_modes[0].natural_frequency_rad_s / std::sqrt(1597.0), 1.0,
              0.05);
  EXPECT_NEAR(r.continuous_modes[0].damping_ratio / 0.852, 1.0, 0.10);
  std::cout << "ARX quantised: fit validation " << r.fit_validation_percent << " %, w_n "
            << r.continuous_modes[0].natural_frequency_rad_s << " zeta "
            << r.continuous_modes[0].damping_ratio << "\n";
}

TEST(Arx, SimulationNotPredictionIsScored) {
  // A first-order model y[k] = 0.9 y[k−1] + 0.1 u[k−1] fitted to data from a
  // different system scores lower in simulation than its one-step R².
  const auto log = SimulateMotor(60.0, 13);
  ArxOptions o;
  o.na = 1;
  o.nb = 1;
  ArxResult r;
  std::string error;
  ASSERT_TRUE(FitArx(log.u, log.y, kTs, o, &r, &error)) << error;
  EXPECT_LT(r.fit_validation_percent,
            99.0);  // first order cannot match a second-order system
  // One-step prediction on the same data is much better (checks that the
  // score is a simulation).
  std::vector<double> pred(log.y.size(), 0.0);
  for (size_t k = 1; k < log.y.size(); ++k)
    pred[k] = -r.model.a[0] * log.y[k - 1] + r.model.b[0] * log.u[k - 1];
  EXPECT_GT(NrmseFitPercent(log.y, pred, 1), r.fit_validation_percent);
}

TEST(Arx, BadInputIsRefusedWithAMessage) {
  ArxResult r;
  std::string error;
  std::vector<double> u(1000, 0.2), y(1000, 0.1);
  EXPECT_FALSE(FitArx(u, y, kTs, ArxOptions(), &r, &error));
  EXPECT_NE(error.find("constant"), std::string::npos) << error;
  std::vector<double> short_u(30, 0.0), short_y(30, 0.0);
  for (size_t k = 0; k < 30; ++k) short_u[k] = std::sin(k);
  EXPECT_FALSE(FitArx(short_u, short_y, kTs, ArxOptions(), &r, &error));
  EXPECT_NE(error.find("training part has 21 samples"), std::string::npos) << error;
  EXPECT_FALSE(FitArx(u, short_y, kTs, ArxOptions(), &r, &error));
  ArxOptions bad;
  bad.nb = 0;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_NE(error.find("nb"), std::string::npos);
}

}  // namespace
}  // namespace feeler::ident
