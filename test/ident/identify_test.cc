#include "feeler/ident/identify.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "feeler/ident/excitation.h"
#include "feeler/ident/transfer_function.h"

namespace feeler::ident {
namespace {

// Truth: the motor G(s) of SYSTEM.md §5 and a rod in air, ω_n = 60 rad/s,
// ζ = 0.05, c = 0.552 N·m/rad, with drag on the absolute tip velocity (§6):
// Γ/θ = −c (s² + 2ζω s)/(s² + 2ζω s + ω²).
constexpr double kRodWn = 60.0, kRodZeta = 0.05, kRodC = 0.552;

Eigen::VectorXd Conv(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  Eigen::VectorXd c = Eigen::VectorXd::Zero(a.size() + b.size() - 1);
  for (int i = 0; i < a.size(); ++i)
    for (int j = 0; j < b.size(); ++j) c[i + j] += a[i] * b[j];
  return c;
}

TransferFunction Motor() {
  TransferFunction g;
  g.numerator = Eigen::Vector2d(-8.13, 1597.0);
  g.denominator = Eigen::Vector3d(1.0, 68.11, 1597.0);
  return g;
}

TransferFunction Rod() {
  TransferFunction g;
  g.numerator = Eigen::Vector3d(-kRodC, -kRodC * 2 * kRodZeta * kRodWn, 0.0);
  g.denominator = Eigen::Vector3d(1.0, 2 * kRodZeta * kRodWn, kRodWn * kRodWn);
  return g;
}

// A bench log: the command stream (default 200 Hz; the reference held by the
// servo between commands), haptic frames at ≈ 77 Hz with ±30 % interval jitter,
// θ in encoder ticks (2π/4096), Γ with 1 mN·m noise (SYSTEM.md §3).
BenchStreams SimulateBench(const Excitation& ref, double seconds, uint64_t seed,
                           double gamma_noise_Nm = 1e-3,
                           int64_t cmd_period_ns = 5'000'000) {
  BenchStreams s;
  const int64_t t0_ns = 1'700'000'000'000'000'000;
  const double cmd_period_s = 1e-9 * cmd_period_ns;
  for (int64_t k = 0; k * cmd_period_ns <= static_cast<int64_t>(seconds * 1e9); ++k) {
    s.cmd_stamp_ns.push_back(t0_ns + k * cmd_period_ns);
    s.theta_ref_rad.push_back(ref.Value(k * cmd_period_s));
  }
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<double> jitter(0.7, 1.3);
  std::normal_distribution<double> noise(0.0, gamma_noise_Nm);
  for (double t = 0.003; t < seconds; t += jitter(gen) / 77.0)
    s.stamp_ns.push_back(t0_ns + static_cast<int64_t>(std::llround(t * 1e9)));

  // Simulate at the union of command and frame stamps so every switch of the
  // held reference is a sample of SimulateHeld (exact up to RK4 error).
  std::vector<int64_t> all = s.cmd_stamp_ns;
  all.insert(all.end(), s.stamp_ns.begin(), s.stamp_ns.end());
  std::sort(all.begin(), all.end());
  all.erase(std::unique(all.begin(), all.end()), all.end());
  std::vector<double> t_all;
  for (int64_t v : all) t_all.push_back(1e-9 * (v - t0_ns));
  // The command in force on each interval of `all` (exact, on integer ns).
  std::vector<double> held(all.size());
  for (size_t i = 0; i < all.size(); ++i) {
    const auto it =
        std::upper_bound(s.cmd_stamp_ns.begin(), s.cmd_stamp_ns.end(), all[i]);
    const auto j = static_cast<size_t>(it - s.cmd_stamp_ns.begin());
    held[i] = s.theta_ref_rad[j == 0 ? 0 : j - 1];
  }
  TransferFunction motor_rod;
  motor_rod.numerator = Conv(Motor().numerator, Rod().numerator);
  motor_rod.denominator = Conv(Motor().denominator, Rod().denominator);
  const auto theta_all = Motor().SimulateHeld(t_all, held, 2e-4);
  const auto gamma_all = motor_rod.SimulateHeld(t_all, held, 2e-4);
  const double q = 2 * M_PI / 4096;
  for (int64_t v : s.stamp_ns) {
    const size_t i = std::lower_bound(all.begin(), all.end(), v) - all.begin();
    s.theta_rad.push_back(q * std::round(theta_all[i] / q));
    s.gamma_Nm.push_back(gamma_all[i] + noise(gen));
  }
  return s;
}

Chirp LogChirp(double seconds) {
  ChirpOptions o;
  o.sweep = ChirpOptions::Sweep::kLogarithmic;
  o.start_hz = 0.2;
  o.end_hz = 25.0;
  o.duration_s = seconds;
  o.amplitude_rad = 0.15;
  return *Chirp::Create(o, nullptr);
}

TEST(IdentifyBench, ChirpLogRecoversMotorAndRod) {
  const Chirp chirp = LogChirp(180.0);
  const auto streams = SimulateBench(chirp, 182.0, 5);
  IdentifyOptions o;
  o.welch_segment_length = 1024;  // 13 s, resolution 0.47 rad/s for the ζ = 0.05 peak
  IdentifyResult r;
  std::string error;
  ASSERT_TRUE(Identify(streams, o, &r, &error)) << error;
  std::cout << r.BriefReport();
  EXPECT_NEAR(r.grid.rate_hz, 77.0, 0.2);
  EXPECT_TRUE(r.grid.gaps.empty());
  // The band comes from the output-error fit's own error: within the chirp's
  // 0.2–25 Hz and below Nyquist.
  EXPECT_GT(r.trustworthy_min_rad_s, 0.0);
  EXPECT_LT(r.trustworthy_min_rad_s, 2.0);
  EXPECT_GT(r.trustworthy_max_rad_s, 100.0);
  EXPECT_LE(r.trustworthy_max_rad_s, r.nyquist_rad_s);

  // Rod: ω_n within 1 %, ζ within 10 % (brief's acceptance figures).
  ASSERT_TRUE(r.rod.identified);
  ASSERT_EQ(r.rod.fit.modes.size(), 1u);
  EXPECT_NEAR(r.rod.fit.modes[0].natural_frequency_rad_s / kRodWn, 1.0, 0.01);
  EXPECT_NEAR(r.rod.fit.modes[0].damping_ratio / kRodZeta, 1.0, 0.10);
  EXPECT_GT(r.rod.fit.fit_percent, 90.0);

  // Motor: ω_n = 39.96 rad/s within 1 %, ζ = 0.852 within 10 %.
  ASSERT_TRUE(r.motor.identified);
  ASSERT_EQ(r.motor.fit.modes.size(), 1u);
  EXPECT_NEAR(r.motor.fit.modes[0].natural_frequency_rad_s / std::sqrt(1597.0), 1.0,
              0.01);
  EXPECT_NEAR(r.motor.fit.modes[0].damping_ratio / 0.852, 1.0, 0.10);
  EXPECT_GT(r.motor.fit.fit_percent, 95.0);

  // FRF points at a few frequencies against the truth. Welch: 3 % and 0.1 rad
  // (jitter, interpolation, aliasing of the 200 Hz command steps, noise;
  // measured ≤ 1.7 % and 0.07 rad at 100 rad/s, where the command steps are
  // largest).
  for (double w : {5.0, 20.0, 40.0, 100.0}) {
    const auto& pts = r.motor.welch.points;
    const auto it = std::min_element(pts.begin(), pts.end(), [&](auto& a, auto& b) {
      return std::abs(a.omega_rad_s - w) < std::abs(b.omega_rad_s - w);
    });
    const auto h = Motor().Evaluate(it->omega_rad_s);
    EXPECT_NEAR(it->magnitude / std::abs(h), 1.0, 0.03) << w;
    EXPECT_NEAR(std::remainder(it->phase_rad - std::arg(h), 2 * M_PI), 0.0, 0.1) << w;
  }
}

TEST(IdentifyBench, AprbsLogGivesAnArxModelOfTheMotor) {
  AprbsOptions ao;
  ao.min_level_rad = -0.3;
  ao.max_level_rad = 0.3;
  ao.min_hold_s = 0.05;
  ao.max_hold_s = 0.5;
  ao.duration_s = 150.0;
  ao.seed = 3;
  const Aprbs aprbs = *Aprbs::Create(ao, nullptr);
  const auto streams = SimulateBench(aprbs, 150.0, 6);
  IdentifyResult r;
  std::string error;
  ASSERT_TRUE(Identify(streams, IdentifyOptions(), &r, &error)) << error;
  std::cout << r.BriefReport();
  // The reference switches between haptic frames and θ is quantised, so the
  // sampled data are not an exact ARX(2,2,1): bound at 95 % on validation and
  // 10 % on the continuous ω_n, 15 % on ζ.
  EXPECT_GT(r.arx.fit_validation_percent, 95.0);
  ASSERT_EQ(r.arx.continuous_modes.size(), 1u);
  EXPECT_NEAR(r.arx.continuous_modes[0].natural_frequency_rad_s / std::sqrt(1597.0), 1.0,
              0.10);
  EXPECT_NEAR(r.arx.continuous_modes[0].damping_ratio / 0.852, 1.0, 0.15);
}

TEST(IdentifyBench, WritesFrfTfAndSummary) {
  const Chirp chirp = LogChirp(100.0);
  auto streams = SimulateBench(chirp, 100.0, 7);
  // A 1 s hole in the haptic stream after frame 6000 (~78 s).
  for (size_t k = 6001; k < streams.stamp_ns.size(); ++k)
    streams.stamp_ns[k] += 1'000'000'000;
  const std::string dir =
      (std::filesystem::temp_directory_path() / "feeler_ident_identify_test").string();
  std::filesystem::remove_all(dir);
  IdentifyResult r;
  std::string error;
  ASSERT_TRUE(IdentifyBench(streams, IdentifyOptions(), dir, &r, &error)) << error;
  ASSERT_EQ(r.grid.gaps.size(), 1u);
  EXPECT_EQ(r.grid.last_input_index, 6000u);  // the longer part before the gap
  auto slurp = [&](const std::string& name) {
    std::ifstream f(dir + "/" + name);
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
  };
  const std::string csv = slurp("frf.csv");
  EXPECT_EQ(csv.rfind("system,method,omega_rad_s,magnitude,phase_rad,coherence,"
                      "relative_std\n",
                      0),
            0u);
  EXPECT_NE(csv.find("\nmotor,oe,"), std::string::npos);
  EXPECT_NE(csv.find("\nrod,oe,"), std::string::npos);
  EXPECT_NE(csv.find("\nmotor,fft,"), std::string::npos);
  EXPECT_NE(csv.find("\nmotor,welch,"), std::string::npos);
  EXPECT_NE(csv.find("\nrod,welch,"), std::string::npos);
  EXPECT_NE(csv.find(",nan,nan\n"), std::string::npos);  // FFT coherence
  const std::string yaml = slurp("tf.yaml");
  for (const char* key :
       {"rod:", "motor:", "numerator:", "denominator:", "poles:", "zeros:", "arx:"})
    EXPECT_NE(yaml.find(key), std::string::npos) << key;
  const std::string json = slurp("summary.json");
  for (const char* key :
       {"\"resonances_rad_s\"", "\"damping\"", "\"fit_percent\"", "\"arx\"",
        "\"fit_train_percent\"", "\"fit_validation_percent\"", "\"na\": 2", "\"nb\": 2",
        "\"nk\": 1", "\"trustworthy_band_rad_s\"", "\"gaps\"", "\"warnings\"", "gap of"})
    EXPECT_NE(json.find(key), std::string::npos) << key;
  std::filesystem::remove_all(dir);
}

TEST(IdentifyBench, ConstantReferenceIsRefused) {
  ChirpOptions co;
  co.amplitude_rad = 1e-12;  // IsValid needs > 0; effectively constant
  const Chirp flat = *Chirp::Create(co, nullptr);
  const auto streams = SimulateBench(flat, 30.0, 8);
  IdentifyResult r;
  std::string error;
  EXPECT_FALSE(Identify(streams, IdentifyOptions(), &r, &error));
  EXPECT_NE(error.find("constant"), std::string::npos) << error;
  EXPECT_NE(error.find("no excitation"), std::string::npos) << error;
}

TEST(IdentifyBench, TooShortLogIsRefused) {
  const Chirp chirp = LogChirp(1.0);
  const auto streams = SimulateBench(chirp, 1.0, 9);  // ~77 frames
  IdentifyResult r;
  std::string error;
  EXPECT_FALSE(Identify(streams, IdentifyOptions(), &r, &error));
  EXPECT_NE(error.find("need at least 128"), std::string::npos) << error;
}

TEST(IdentifyBench, ShortLogShrinksTheWelchSegmentWithAWarning) {
  const Chirp chirp = LogChirp(10.0);
  const auto streams = SimulateBench(chirp, 10.0, 10);  // ~770 frames < 2 × 512
  IdentifyResult r;
  std::string error;
  ASSERT_TRUE(Identify(streams, IdentifyOptions(), &r, &error)) << error;
  EXPECT_EQ(r.welch_segment_length, 256u);
  EXPECT_TRUE(std::any_of(r.warnings.begin(), r.warnings.end(), [](const std::string& w) {
    return w.find("too short for Welch") != std::string::npos;
  }));
}

TEST(IdentifyBench, MismatchedStreamsAreRefused) {
  BenchStreams s;
  s.stamp_ns = {1, 2, 3};
  s.theta_rad = {0, 0};
  s.gamma_Nm = {0, 0, 0};
  s.cmd_stamp_ns = {1};
  s.theta_ref_rad = {0};
  IdentifyResult r;
  std::string error;
  EXPECT_FALSE(Identify(s, IdentifyOptions(), &r, &error));
  EXPECT_NE(error.find("theta_rad 2"), std::string::npos) << error;
  IdentifyOptions o;
  o.rod_numerator_order = 3;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("rod orders"), std::string::npos) << error;
}

}  // namespace
}  // namespace feeler::ident
