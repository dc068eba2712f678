// Bench identification against ground truth: simulated bench logs (the
// simulator's bench scenarios, read back through the log format) and a
// two-mode rod driven directly with the modal model.
#include "feeler/pipeline/identify_log.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "common/scenario_run.h"
#include "feeler/ident/excitation.h"
#include "feeler/model/modal.h"
#include "feeler/model/motor.h"
#include "feeler/model/rod_dynamics.h"
#include "feeler/sensors/encoder.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace feeler::pipeline {
namespace {
namespace fs = std::filesystem;

std::string Slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// The parsed file (null, with a test failure, if it is not valid JSON).
nlohmann::json ReadJson(const std::string& path) {
  std::ifstream f(path);
  const nlohmann::json j = nlohmann::json::parse(f, nullptr, /*allow_exceptions=*/false);
  EXPECT_FALSE(j.is_discarded()) << path << " is not valid JSON";
  return j;
}

// A simulated bench log and the truth model's first natural frequency.
struct BenchRun {
  sim::Scenario scenario;
  config::SystemConfig system;
  std::string dir;
  std::shared_ptr<testing::TempDir> log;  // keeps the log directory
  double rod_omega_n_rad_s = 0.0;         ///< Lumped model the simulator runs.
};

BenchRun SimulateBench(const std::string& name,
                       const std::vector<std::string>& overrides = {}) {
  const testing::ScenarioRun run = testing::RunScenario(name, overrides);
  EXPECT_TRUE(run.ok) << run.error;
  BenchRun r;
  r.scenario = run.scenario;
  r.system = run.system;
  r.dir = run.dir;
  r.log = run.log;
  // The truth rod exactly as the simulator builds it (simulator.cc).
  config::SystemConfig sys = r.system;
  sys.medium = r.scenario.medium;
  config::TipConfig tip = sys.tip;
  const auto& fx = r.scenario.effects.model;
  if (!fx.tip_sphere_radius.enabled)
    tip.radius_m = 0.0;
  else if (fx.tip_sphere_radius.value > 0)
    tip.radius_m = fx.tip_sphere_radius.value;
  r.rod_omega_n_rad_s =
      model::RodDynamics(sys.rod, tip, fx, sys.fluid_density()).natural_frequency_rad_s();
  return r;
}

IdentifyLogOptions OptionsFor(const BenchRun& run, const std::string& out) {
  IdentifyLogOptions o;
  o.log_dir = run.dir;
  o.output_dir = out;
  o.config = run.system;
  o.config.medium = run.scenario.medium;
  return o;
}

std::string OutDir(const std::string& name) {
  return (fs::temp_directory_path() /
          ("feeler_ident_out_" + name + "_" + std::to_string(::getpid())))
      .string();
}

bool HasWarning(const std::vector<std::string>& w, const std::string& s) {
  return std::any_of(w.begin(), w.end(), [&](const std::string& x) {
    return x.find(s) != std::string::npos;
  });
}

// bench_air_chirp (seed 11): 60 s at ≈ 77 Hz, log chirp 0.5–20 Hz of 0.01 rad
// after a release test. The rod resonance (lumped model, ω_n ≈ 36.3 rad/s,
// ζ = 0.01) must come out within 2 % (the acceptance figure of the tracker
// issue). Welch segments of 1024 samples (13 s, 0.47 rad/s bins) keep the
// lightly damped peak within a few bins.
TEST(IdentifyLog, AirChirpFirstModeWithinTwoPercent) {
  const BenchRun run = SimulateBench("bench_air_chirp");
  const std::string out = OutDir("air");
  fs::remove_all(out);
  IdentifyLogOptions o = OptionsFor(run, out);
  o.identify.welch_segment_length = 1024;
  IdentifyLogSummary s;
  ASSERT_TRUE(IdentifyLog(o, &s)) << s.error;
  std::cout << s.BriefReport();
  ASSERT_TRUE(s.result.rod.identified);
  ASSERT_EQ(s.result.rod.fit.modes.size(), 1u);
  const double wn = s.result.rod.fit.modes[0].natural_frequency_rad_s;
  EXPECT_NEAR(wn / run.rod_omega_n_rad_s, 1.0, 0.02)
      << wn << " vs " << run.rod_omega_n_rad_s;
  EXPECT_GT(s.result.rod.fit.fit_percent, 80.0);  // measured 87 %
  // The damping-independent estimate agrees (measured 0.7 % high: the sharp
  // ζ = 0.01 peak spans few Welch bins).
  ASSERT_TRUE(s.result.rod_structural_ok);
  EXPECT_NEAR(s.result.rod_structural.omega_n_rad_s / run.rod_omega_n_rad_s, 1.0, 0.02);
  // The headline figures in summary.json are the rod's.
  nlohmann::json json = ReadJson(out + "/summary.json");
  EXPECT_EQ(json["system"], "rod");
  ASSERT_EQ(json["resonances_rad_s"].size(), 1u) << json.dump();
  EXPECT_EQ(json["resonances_rad_s"][0].get<double>(), wn);  // written round-trip exact
  const std::string report = Slurp(out + "/report.md");
  EXPECT_NE(report.find("| rod (theta_rad → gamma_Nm) | 2/2 |"), std::string::npos)
      << report;
  EXPECT_NE(report.find("bode.png"), std::string::npos);
  fs::remove_all(out);
  fs::remove_all(run.dir);
}

// bench_water_chirp: the same rod in water, where added mass lowers ω_n to
// ≈ 32 rad/s and quadratic drag on the absolute tip velocity adds a damping
// that grows with the velocity amplitude (ζ_eq ≈ 0.46 s/rad × |Θ̇|), so it
// changes along the sweep and no single linear model holds (SYSTEM.md §6): at
// the scenario's 0.05 rad the linear fit puts ω_n ≈ 27 % low (ζ ≈ 0.43). The
// damping-independent estimate (rod_fit.h) must be within 2 % of the truth
// model's ω_n at the shipped amplitude (measured 1.8 % low for seed 12: the
// describing function of the drag is only the first harmonic) and at
// 0.005 rad (measured 0.8 % low), where also the linear fit comes within 5 %
// (measured 3.5 % low) and the equivalent damping is lower.
TEST(IdentifyLog, WaterChirpFirstMode) {
  double max_damping[2] = {0, 0};
  const char* amplitudes[2] = {"0.05", "0.005"};
  for (int i = 0; i < 2; ++i) {
    const BenchRun run = SimulateBench(
        "bench_water_chirp", {std::string("motor.chirp_amplitude_rad=") + amplitudes[i]});
    const std::string out = OutDir("water");
    fs::remove_all(out);
    IdentifyLogOptions o = OptionsFor(run, out);
    o.identify.welch_segment_length = 1024;
    IdentifyLogSummary s;
    ASSERT_TRUE(IdentifyLog(o, &s)) << s.error;
    std::cout << "amplitude " << amplitudes[i] << " rad:\n" << s.result.BriefReport();
    ASSERT_TRUE(s.result.rod_structural_ok);
    const auto& rs = s.result.rod_structural;
    EXPECT_NEAR(rs.omega_n_rad_s / run.rod_omega_n_rad_s, 1.0, 0.02)
        << amplitudes[i] << ": " << rs.omega_n_rad_s << " vs " << run.rod_omega_n_rad_s;
    max_damping[i] = *std::max_element(rs.damping.begin(), rs.damping.end());
    if (i == 1) {
      ASSERT_EQ(s.result.rod.fit.modes.size(), 1u);
      EXPECT_NEAR(
          s.result.rod.fit.modes[0].natural_frequency_rad_s / run.rod_omega_n_rad_s, 1.0,
          0.05);
    }
    EXPECT_TRUE(ReadJson(out + "/summary.json")["rod"].contains("damping_independent"));
    fs::remove_all(out);
    fs::remove_all(run.dir);
  }
  EXPECT_GT(max_damping[0], max_damping[1]);
}

// bench_motor_aprbs (seed 13): 120 s of APRBS references, ±0.3 rad, holds
// 0.05–0.6 s. ARX(2, 2, 1) on the 77 Hz grid: ≥ 90 % NRMSE fit on the held-out
// last 30 % (the acceptance figure of the tracker issue).
TEST(IdentifyLog, MotorAprbsArxFitAboveNinetyPercentOnValidation) {
  const BenchRun run = SimulateBench("bench_motor_aprbs");
  const std::string out = OutDir("aprbs");
  fs::remove_all(out);
  IdentifyLogOptions o = OptionsFor(run, out);
  IdentifyLogSummary s;
  ASSERT_TRUE(IdentifyLog(o, &s)) << s.error;
  std::cout << s.BriefReport();
  EXPECT_EQ(s.result.arx.model.a.size(), 2);
  EXPECT_EQ(s.result.arx.model.b.size(), 2);
  EXPECT_GE(s.result.arx.fit_validation_percent, 90.0);
  EXPECT_GT(s.result.arx.num_validation, 0.25 * s.result.grid.size());
  EXPECT_EQ(
      ReadJson(out + "/summary.json")["arx"]["fit_validation_percent"].get<double>(),
      s.result.arx.fit_validation_percent);
  fs::remove_all(out);
  fs::remove_all(run.dir);
}

// A fixed motor: nothing excites the system, the log is refused with the reason.
TEST(IdentifyLog, LogWithoutExcitationIsRefused) {
  const BenchRun run =
      SimulateBench("bench_air_chirp", {"duration_s=20", "motor.type=fixed"});
  const std::string out = OutDir("fixed");
  IdentifyLogSummary s;
  EXPECT_FALSE(IdentifyLog(OptionsFor(run, out), &s));
  EXPECT_NE(s.error.find("no excitation"), std::string::npos) << s.error;
  EXPECT_NE(s.error.find(run.dir), std::string::npos) << s.error;
  fs::remove_all(out);
  fs::remove_all(run.dir);
}

// Too short for the band: 4 s (≈ 300 frames) gives Welch segments of 128
// samples and a warning that the resolution is coarser than the band asks;
// 1.5 s (< 128 frames) is refused.
TEST(IdentifyLog, ShortLogIsWarnedOrRefused) {
  {
    const BenchRun run = SimulateBench("bench_air_chirp", {"duration_s=6"});
    const std::string out = OutDir("short");
    IdentifyLogOptions o = OptionsFor(run, out);
    o.identify.band_min_rad_s = 3.0;  // 0.5 Hz, the chirp's start
    IdentifyLogSummary s;
    ASSERT_TRUE(IdentifyLog(o, &s)) << s.error;
    EXPECT_LT(s.result.welch_segment_length, 512u);
    EXPECT_TRUE(HasWarning(s.result.warnings, "too short")) << s.BriefReport();
    EXPECT_NE(Slurp(out + "/report.md").find("too short"), std::string::npos);
    fs::remove_all(out);
    fs::remove_all(run.dir);
  }
  {
    const BenchRun run = SimulateBench("bench_air_chirp", {"duration_s=1.5"});
    IdentifyLogSummary s;
    EXPECT_FALSE(IdentifyLog(OptionsFor(run, OutDir("tiny")), &s));
    EXPECT_NE(s.error.find("samples"), std::string::npos) << s.error;
    fs::remove_all(run.dir);
  }
}

// A 2 s hole in haptic.csv: identified on the longest gap-free part, the gap
// and the part kept stated in summary.json and report.md.
TEST(IdentifyLog, GapIsReportedAndTheLongestPartUsed) {
  const BenchRun run = SimulateBench("bench_air_chirp", {"duration_s=40"});
  const std::string haptic = run.dir + "/haptic.csv";
  std::istringstream in(Slurp(haptic));
  std::ofstream f(haptic);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    // Rows 2000–2153 (≈ 2 s at 77 Hz) removed: a gap at ≈ 26 s.
    if (n < 2000 || n > 2153) f << line << "\n";
  }
  f.close();
  const std::string out = OutDir("gap");
  IdentifyLogSummary s;
  ASSERT_TRUE(IdentifyLog(OptionsFor(run, out), &s)) << s.error;
  ASSERT_EQ(s.result.grid.gaps.size(), 1u);
  EXPECT_NEAR(s.result.grid.gaps[0].duration_s(), 2.0, 0.1);
  EXPECT_LT(s.result.duration_s, 27.0);  // the part before the gap
  EXPECT_TRUE(HasWarning(s.result.warnings, "longest gap-free segment"));
  nlohmann::json json = ReadJson(out + "/summary.json");
  ASSERT_EQ(json["gaps"].size(), 1u);
  EXPECT_NEAR(json["gaps"][0]["duration_s"].get<double>(), 2.0, 0.1);
  EXPECT_NE(Slurp(out + "/report.md").find("gaps: 1"), std::string::npos);
  fs::remove_all(out);
  fs::remove_all(run.dir);
}

TEST(IdentifyLog, MissingFilesAreNamed) {
  const std::string dir = OutDir("nocmd");
  fs::remove_all(dir);
  IdentifyLogOptions o;
  o.log_dir = dir;
  o.output_dir = dir + "/out";
  IdentifyLogSummary s;
  EXPECT_FALSE(IdentifyLog(o, &s));
  EXPECT_NE(s.error.find("no such log directory"), std::string::npos) << s.error;

  const BenchRun run = SimulateBench("bench_air_chirp", {"duration_s=5"});
  fs::remove(run.dir + "/motor_cmd.csv");
  o = OptionsFor(run, dir);
  EXPECT_FALSE(IdentifyLog(o, &s));
  EXPECT_NE(s.error.find("motor_cmd.csv"), std::string::npos) << s.error;
  fs::remove_all(run.dir);
  fs::remove_all(dir);
}

// Two bending modes in air. The simulator runs the lumped single-mode rod and
// its haptic stream (≈ 77 Hz) cannot see the second mode (≈ 302 rad/s, above
// the 242 rad/s Nyquist frequency), so this bench is simulated here with the
// modal model (model/modal.h, 2 modes, ζ = 0.01) driven by the servo model of
// SYSTEM.md §5 at 2 kHz, sampled by a 400 Hz haptic stream with ±20 % interval
// jitter, the encoder's quantisation on θ and 1 mN·m noise on Γ. A linear
// chirp 0.5–70 Hz of 0.1 rad excites both modes (a logarithmic one spends too
// little time near ω_2, where θ is only a few encoder ticks: the quantisation
// then swamps Welch's averaged input spectrum). Acceptance (tracker issue): mode 1
// within 2 %, mode 2 within 5 % of the model's ω_1, ω_2.
TEST(IdentifyLog, TwoModeRodInAirBothResonances) {
  config::SystemConfig sys;
  sys.medium = "air";
  config::ModelEffects fx = sys.model;
  fx.quadratic_drag.enabled = false;
  model::ModalRodDynamics rod(sys.rod, sys.tip, fx, sys.fluid_density(), 2);
  const double dt = 5e-4;
  model::MotorModel motor(sys.motor, fx, dt);
  ident::ChirpOptions co;
  co.sweep = ident::ChirpOptions::Sweep::kLinear;
  co.start_hz = 0.5;
  co.end_hz = 70.0;
  co.amplitude_rad = 0.1;
  co.duration_s = 100.0;
  const ident::Chirp chirp = *ident::Chirp::Create(co, nullptr);

  ident::BenchStreams s;
  std::mt19937_64 gen(21);
  std::uniform_int_distribution<int> steps(4, 6);  // 2–3 ms: 400 Hz ± 20 %
  std::normal_distribution<double> noise(0.0, 1e-3);
  const int64_t t0 = 1'700'000'000'000'000'000;
  const int64_t dt_ns = 500'000;
  int next_frame = steps(gen);
  const Eigen::Vector3d p_BA(sys.joint.offset_m, 0.0, 0.0);
  const int64_t n_steps = static_cast<int64_t>((co.duration_s + 1.0) / dt);
  for (int64_t k = 0; k < n_steps; ++k) {
    const double ref = chirp.Value(k * dt);
    s.cmd_stamp_ns.push_back(t0 + k * dt_ns);
    s.theta_ref_rad.push_back(ref);
    motor.Step(ref);
    rod.Step(dt, model::MakeRodBaseMotion(0.0, Eigen::Vector3d::Zero(),
                                          Eigen::Vector3d::Zero(), p_BA, motor.theta(),
                                          motor.theta_dot(), motor.theta_ddot()));
    if (--next_frame == 0) {
      next_frame = steps(gen);
      s.stamp_ns.push_back(t0 + (k + 1) * dt_ns);
      s.theta_rad.push_back(sensors::QuantizeAngle(motor.theta(), sys.motor.zero_ticks,
                                                   sys.motor.ticks_per_rev));
      s.gamma_Nm.push_back(rod.BaseMoment() + noise(gen));
    }
  }
  // Default (automatic) rod order: the output-error fit on the stamps
  // (issue 19: the first mode must not be dropped).
  ident::IdentifyOptions o;
  o.welch_segment_length = 8192;  // 20 s, 0.31 rad/s bins
  // θ's spectrum falls as |G|²/ω past the servo's bandwidth: at ω_2 it is
  // ~1e-5 of its peak, so the default band cut (1e-3) would stop short of the
  // second mode.
  o.input_energy_threshold = 1e-6;
  // A linear sweep spends 0.7 s per Hz: below ~1.5 Hz only the first Welch
  // segment sees excitation; the band starts where every segment-average is
  // dominated by the sweep, and ends short of the chirp's 440 rad/s.
  o.band_min_rad_s = 10.0;
  o.band_max_rad_s = 420.0;
  // Coherence weights (absolute error): with 1/|H|² weights the deep
  // antiresonance between the modes (|H| ≈ 0.02, poor coherence) dominates and
  // the fit loses the first mode (measured: fit 30 %, one mode found).
  o.weighting = ident::TfFitOptions::Weighting::kCoherence;
  ident::IdentifyResult r;
  std::string error;
  ASSERT_TRUE(ident::Identify(s, o, &r, &error)) << error;
  std::cout << r.BriefReport() << "model: ω1 " << rod.omega(0) << ", ω2 " << rod.omega(1)
            << " rad/s\n";
  ASSERT_TRUE(r.rod.identified);
  // Every resonance found is reported; the two inside the trustworthy band
  // must be the rod's. A mode fitted beyond the band (the chirp stops at
  // 440 rad/s; a third one at ≈ 650 rad/s takes up the servo zero's rise in the
  // base acceleration) is reported with a warning and not counted here.
  std::vector<ident::Mode> in_band;
  for (const auto& m : r.rod.fit.modes)
    if (m.natural_frequency_rad_s <= r.band_max_rad_s) in_band.push_back(m);
  ASSERT_EQ(in_band.size(), 2u);
  EXPECT_NEAR(in_band[0].natural_frequency_rad_s / rod.omega(0), 1.0, 0.02);
  EXPECT_NEAR(in_band[1].natural_frequency_rad_s / rod.omega(1), 1.0, 0.05);
  // And they are the rod's modes: stable and lightly damped (ζ = 0.01 in the
  // model; the Welch smearing biases ζ up, hence the bound 0.05).
  for (const auto& m : in_band) {
    EXPECT_GT(m.damping_ratio, 0.0);
    EXPECT_LT(m.damping_ratio, 0.05);
  }
  EXPECT_GT(r.band_max_rad_s, 1.1 * rod.omega(1));
}

}  // namespace
}  // namespace feeler::pipeline

namespace feeler::pipeline {
namespace {

// Issue 20: bench_air_jitter (log chirp 0.5 Hz → 0.45 × the rate of
// 0.03 rad, references at 1 kHz, the rod's first three modes) at 77, 200 and
// 400 Hz, with frame-interval jitter of std 0 and 30 % of the period
// (Gaussian, clipped at ±50 %: harsher than a uniform ±30 %), 20 s each,
// default options. Tolerances are issue 20's: motor validation fit ≥ 95 %,
// ω_n and ζ within 2 % (measured ≤ 0.4 %); each modal frequency of the
// truth rod that lies in the stated trustworthy band found within 1 %
// (measured ≤ 0.05 %), and the first mode always in the band; the fitted
// response within 3 × the band's bound (2 % relative standard error) of the
// true servo everywhere in the motor's band (the band's own check).
TEST(IdentifyLog, JitteryStreamsGiveTheServoAndEveryRodModeInTheBand) {
  for (const double rate : {77.0, 200.0, 400.0}) {
    for (const double jitter : {0.0, 0.3}) {
      SCOPED_TRACE(std::to_string(rate) + " Hz, jitter " + std::to_string(jitter));
      const BenchRun run = SimulateBench(
          "bench_air_jitter",
          {"config.sensors.ft.rate_hz=" + std::to_string(rate),
           "sensors.haptic_jitter_std_s=" + std::to_string(jitter / rate),
           "motor.chirp_end_hz=" + std::to_string(0.45 * rate), "duration_s=20"});
      const std::string out = OutDir("jitter");
      IdentifyLogSummary s;
      ASSERT_TRUE(IdentifyLog(OptionsFor(run, out), &s)) << s.error;
      std::cout << s.result.BriefReport();
      const ident::IdentifyResult& r = s.result;

      ASSERT_TRUE(r.motor.output_error);
      ASSERT_EQ(r.motor.fit.modes.size(), 1u);
      const double wn = std::sqrt(1597.0), zeta = 68.11 / (2.0 * wn);
      EXPECT_GE(r.motor.fit.fit_percent, 95.0);
      EXPECT_NEAR(r.motor.fit.modes[0].natural_frequency_rad_s / wn, 1.0, 0.02);
      EXPECT_NEAR(r.motor.fit.modes[0].damping_ratio / zeta, 1.0, 0.02);
      // The simulated servo: 0.985 G(s), acting on each reference one physics
      // step (1 ms) before its stamp; the model: Ĝ(s) after the estimated delay.
      ident::TransferFunction g;
      g.numerator = Eigen::Vector2d(-8.13 * 0.985, 1597.0 * 0.985);
      g.denominator = Eigen::Vector3d(1.0, 68.11, 1597.0);
      ASSERT_GT(r.motor.band_max_rad_s, r.motor.band_min_rad_s);
      double worst = 0.0;
      for (int i = 0; i <= 50; ++i) {
        const double w =
            r.motor.band_min_rad_s *
            std::pow(r.motor.band_max_rad_s / r.motor.band_min_rad_s, i / 50.0);
        const std::complex<double> truth =
            g.Evaluate(w) * std::exp(std::complex<double>(0.0, w * 1e-3));
        const std::complex<double> model =
            r.motor.oe.model.Evaluate(w) *
            std::exp(std::complex<double>(0.0, -w * r.motor.oe.delay_s));
        worst = std::max(worst, std::abs(model - truth) / std::abs(truth));
      }
      EXPECT_LT(worst, s.options.max_unmodelled + 3.0 * s.options.max_relative_std);

      // The truth rod (simulator.cc builds the modal rod like this).
      config::SystemConfig sys = run.system;
      sys.medium = run.scenario.medium;
      const model::ModalRodDynamics rod(sys.rod, sys.tip, run.scenario.effects.model,
                                        sys.fluid_density(), 3);
      ASSERT_TRUE(r.rod.identified);
      EXPECT_TRUE(ident::InBand(r.rod, rod.omega(0)));
      for (int i = 0; i < 3; ++i) {
        if (!ident::InBand(r.rod, rod.omega(i))) continue;
        double best = std::numeric_limits<double>::infinity();
        for (const auto& m : r.rod.fit.modes)
          best = std::min(best, std::abs(m.natural_frequency_rad_s / rod.omega(i) - 1.0));
        EXPECT_LT(best, 0.01) << "mode " << i << " at " << rod.omega(i) << " rad/s";
      }
      // The second mode is reported whether in the band or not (issue 19).
      if (rate >= 200.0) {
        ASSERT_EQ(r.rod.fit.modes.size(), 2u);
        EXPECT_NEAR(r.rod.fit.modes[1].natural_frequency_rad_s / rod.omega(1), 1.0, 0.01);
      }
      fs::remove_all(out);
    }
  }
}

}  // namespace
}  // namespace feeler::pipeline
