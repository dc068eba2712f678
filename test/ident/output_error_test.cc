#include "feeler/ident/output_error.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "feeler/ident/excitation.h"

namespace feeler::ident {
namespace {

// SYSTEM.md §5: the servo with its non-minimum-phase zero.
TransferFunction Servo() {
  TransferFunction g;
  g.numerator = Eigen::Vector2d(-8.13, 1597.0);
  g.denominator = Eigen::Vector3d(1.0, 68.11, 1597.0);
  return g;
}

// A logarithmic chirp held at 1 kHz, and jittery sample stamps at rate_hz
// with uniform jitter ±jitter × the period.
void MakeLog(double rate_hz, double jitter, double end_hz, double duration_s,
             HeldSignal* u, std::vector<int64_t>* t_ns) {
  ChirpOptions co;
  co.sweep = ChirpOptions::Sweep::kLogarithmic;
  co.amplitude_rad = 0.05;
  co.start_hz = 0.5;
  co.end_hz = end_hz;
  co.duration_s = duration_s;
  std::string e;
  auto chirp = Chirp::Create(co, &e);
  ASSERT_TRUE(chirp) << e;
  for (int64_t t = 0; t <= static_cast<int64_t>(duration_s * 1e9); t += 1000000) {
    u->t_ns.push_back(t);
    u->value.push_back(chirp->Value(1e-9 * static_cast<double>(t)));
  }
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> jit(-jitter, jitter);
  const double period_s = 1.0 / rate_hz;
  for (double t = 0.0137; t < duration_s; t += period_s)
    t_ns->push_back(static_cast<int64_t>(std::llround(1e9 * (t + jit(rng) * period_s))));
}

TEST(OutputError, HeldSimulationMatchesTheRungeKuttaReference) {
  HeldSignal u;
  std::vector<int64_t> t_ns;
  MakeLog(200.0, 0.3, 60.0, 4.0, &u, &t_ns);
  const std::vector<double> y = SimulateHeldModel(u, t_ns, Servo());
  // RK4 reference on the union of input and sample stamps (the input held).
  std::vector<double> ts, us;
  size_t j = 0;
  for (int64_t t : t_ns) {
    while (j < u.t_ns.size() && u.t_ns[j] <= t) {
      ts.push_back(1e-9 * static_cast<double>(u.t_ns[j]));
      us.push_back(u.value[j]);
      ++j;
    }
    ts.push_back(1e-9 * static_cast<double>(t));
    us.push_back(u.value[j - 1]);
  }
  // Start both from rest at the first sample.
  const double t0 = 1e-9 * static_cast<double>(t_ns.front());
  std::vector<double> ts0, us0;
  for (size_t k = 0; k < ts.size(); ++k)
    if (ts[k] >= t0) {
      ts0.push_back(ts[k]);
      us0.push_back(us[k]);
    }
  const std::vector<double> ref = Servo().SimulateHeld(ts0, us0, 1e-5);
  ASSERT_EQ(ref.size(), ts0.size());
  double max_err = 0.0;
  size_t i = 0;
  for (size_t k = 0; k < ts0.size() && i < t_ns.size(); ++k)
    if (std::abs(ts0[k] - 1e-9 * static_cast<double>(t_ns[i])) < 1e-12) {
      max_err = std::max(max_err, std::abs(ref[k] - y[i]));
      ++i;
    }
  EXPECT_EQ(i, t_ns.size());
  // RK4 at 10 µs steps is exact to ~1e-9 of the 0.05 rad amplitude; the
  // exponential solution is exact: a looser 1e-7 rad still catches any
  // wrong residue or a hold shifted by one stamp (≈ 1e-3 rad).
  EXPECT_LT(max_err, 1e-7);
}

TEST(OutputError, RecoversTheServoFromJitteryStampsWithQuantisedOutput) {
  HeldSignal u;
  std::vector<int64_t> t_ns;
  MakeLog(77.0, 0.3, 0.45 * 77.0, 30.0, &u, &t_ns);
  std::vector<double> y = SimulateHeldModel(u, t_ns, Servo());
  const double tick = 2.0 * M_PI / 4096.0;  // the encoder
  for (double& v : y) v = tick * std::round(v / tick);
  OeStructure s;
  s.numerator_order = 1;
  s.denominator_order = 2;
  OeOptions o;
  o.grid_min_rad_s = 2.0;
  o.grid_max_rad_s = M_PI * 77.0;
  OeFit fit;
  std::string e;
  ASSERT_TRUE(FitOutputErrorFromGrid(u, t_ns, y, s, o, &fit, &e)) << e;
  ASSERT_EQ(fit.modes.size(), 1u);
  // True ω_n = √1597 = 39.96 rad/s, ζ = 68.11/(2·39.96) = 0.852. With only
  // the encoder's quantisation (0.44 mrad RMS on a 35 mrad signal) the
  // estimate is within a few 0.1 %; 1 % is a fifth of issue 20's 2 %
  // target and fails for a hold shifted by a stamp or resampled data.
  EXPECT_NEAR(fit.modes[0].natural_frequency_rad_s, std::sqrt(1597.0),
              0.01 * std::sqrt(1597.0));
  EXPECT_NEAR(fit.modes[0].damping_ratio, 0.852, 0.01 * 0.852);
  EXPECT_GT(fit.fit_validation_percent, 95.0);
  // The method's own error is small where the servo is excited and grows
  // above its bandwidth; the true response lies within 4σ + 0.5 % there.
  for (double w : {5.0, 20.0, 40.0, 100.0}) {
    const double rel = std::abs(fit.model.Evaluate(w) - Servo().Evaluate(w)) /
                       std::abs(Servo().Evaluate(w));
    EXPECT_LT(rel, 4.0 * fit.RelativeStd(w) + 0.005) << w;
  }
}

TEST(OutputError, EstimatesTheDelayBetweenTheCommandStampsAndTheServo) {
  HeldSignal u;
  std::vector<int64_t> t_ns;
  MakeLog(200.0, 0.3, 90.0, 20.0, &u, &t_ns);
  // The servo acts 1 ms before each stamp (as the simulator's does).
  HeldSignal acted = u;
  for (int64_t& t : acted.t_ns) t -= 1000000;
  const std::vector<double> y = SimulateHeldModel(acted, t_ns, Servo());
  OeStructure s;
  s.estimate_delay = true;
  OeOptions o;
  o.grid_min_rad_s = 2.0;
  o.grid_max_rad_s = M_PI * 200.0;
  OeFit fit;
  std::string e;
  ASSERT_TRUE(FitOutputErrorFromGrid(u, t_ns, y, s, o, &fit, &e)) << e;
  // Noise-free: the delay to 1 µs and the servo to 0.1 % (a fixed zero delay
  // instead puts ω_n 0.7 % and ζ 0.5 % off, measured on simulator logs).
  EXPECT_NEAR(fit.delay_s, -1e-3, 1e-6);
  ASSERT_EQ(fit.modes.size(), 1u);
  EXPECT_NEAR(fit.modes[0].natural_frequency_rad_s / std::sqrt(1597.0), 1.0, 1e-3);
  EXPECT_NEAR(fit.modes[0].damping_ratio / 0.852, 1.0, 1e-3);
}

TEST(OutputError, UnmodelledResponseIsTheMissingPartOfTheResponse) {
  HeldSignal u;
  std::vector<int64_t> t_ns;
  MakeLog(200.0, 0.3, 60.0, 20.0, &u, &t_ns);
  const std::vector<double> y = SimulateHeldModel(u, t_ns, Servo());
  // A model 10 % low in gain leaves 0.1 G in the residual.
  std::vector<double> residual(y.size());
  for (size_t i = 0; i < y.size(); ++i) residual[i] = 0.1 * y[i];
  const std::vector<double> w = {5.0, 20.0, 40.0, 100.0, 200.0};
  const auto dy = UnmodelledResponse(u, 0.0, t_ns, residual, w);
  for (size_t k = 0; k < w.size(); ++k) {
    const std::complex<double> expect = 0.1 * Servo().Evaluate(w[k]);
    // Trapezoid sums on the stamps (period h = 5 ms, jittered by ±30 %) err
    // by about (ωh)²/12 of the correction (8 % at 200 rad/s, measured
    // 10.8 %; 2 % at 100 rad/s): bound 3 % + (ωh)²/8.
    const double wh = w[k] / 200.0;
    EXPECT_LT(std::abs(dy[k] - expect) / std::abs(expect), 0.03 + wh * wh / 8.0) << w[k];
  }
}

}  // namespace
}  // namespace feeler::ident
