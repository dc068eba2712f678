// Self-calibration in the batch smoother (feeler/estimation/calibration.h):
// the switches, the calibrated residuals against the plain ones, and, on
// simulated logs with one effect of SYSTEM.md §10 injected at a time, the
// recovered value, its σ, its observability and the contact error after the
// re-localisation with it.
#include "feeler/estimation/calibration.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "../common/scenario_run.h"
#include "common/temp_dir.h"
#include "feeler/config/system_config.h"
#include "feeler/config/yaml_config.h"
#include "feeler/estimation/batch_calibration.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/evaluation/reconstruction_evaluation.h"
#include "feeler/io/log_directory.h"
#include "feeler/model/rod.h"
#include "feeler/pipeline/decode_log.h"
#include "feeler/pipeline/localise_log.h"
#include "feeler/pipeline/reconstruct.h"

namespace feeler::estimation {
namespace {

TEST(CalibrationOptions, ParsesNoneAllAndListsAndRefusesUnknownIds) {
  CalibrationOptions o;
  std::string error;
  ASSERT_TRUE(o.SetStates("all", &error)) << error;
  EXPECT_TRUE(o.stiffness_scale && o.encoder_offset && o.ft_bias && o.time_offset &&
              o.lever_arm);
  ASSERT_TRUE(o.SetStates("time_offset,mocap_lever_arm", &error)) << error;
  EXPECT_TRUE(o.time_offset && o.lever_arm);
  EXPECT_FALSE(o.stiffness_scale || o.encoder_offset || o.ft_bias);
  EXPECT_EQ(o.StatesString(), "time_offset,mocap_lever_arm");
  EXPECT_FALSE(o.SetStates("time_offset,stiffnes", &error));
  EXPECT_NE(error.find("stiffnes"), std::string::npos) << error;
  // A refused list leaves the switches as they were.
  EXPECT_TRUE(o.time_offset && o.lever_arm);
  ASSERT_TRUE(o.SetStates("none", &error));
  EXPECT_FALSE(o.Any());
  EXPECT_EQ(o.StatesString(), "none");
}

TEST(CalibrationOptions, FromConfigTakesTheConfigsStatesAndPriors) {
  config::SystemConfig c;
  std::string error;
  ASSERT_TRUE(
      config::ApplyOverrides({"estimation.calibration.states=time_offset,stiffness_scale",
                              "estimation.calibration.time_offset_std_s=0.005",
                              "estimation.calibration.stiffness_scale_prior=1.2",
                              "sensors.mocap.p_BM_m=[0.01, 0.02, 0.03]"},
                             &c, &error))
      << error;
  const CalibrationOptions o = CalibrationOptions::FromConfig(c);
  EXPECT_TRUE(o.time_offset && o.stiffness_scale);
  EXPECT_FALSE(o.encoder_offset || o.ft_bias || o.lever_arm);
  EXPECT_EQ(o.priors.time_offset_std_s, 0.005);
  EXPECT_EQ(o.priors.stiffness_scale_prior, 1.2);
  EXPECT_EQ(o.priors.states, "stiffness_scale,time_offset");
  EXPECT_EQ(o.lever_arm_prior_m, Eigen::Vector3d(0.01, 0.02, 0.03));
  // A list the smoother cannot read, or a σ of zero, is refused by the loader
  // naming the key.
  config::SystemConfig d;
  EXPECT_FALSE(
      config::ApplyOverrides({"estimation.calibration.states=stiffnes"}, &d, &error));
  EXPECT_NE(error.find("estimation.calibration.states"), std::string::npos) << error;
  EXPECT_FALSE(
      config::ApplyOverrides({"estimation.calibration.time_offset_std_s=0"}, &d, &error));
  EXPECT_NE(error.find("estimation.calibration.time_offset_std_s"), std::string::npos)
      << error;
}

}  // namespace
}  // namespace feeler::estimation

namespace feeler::pipeline {
namespace {

struct Outcome {
  ReconstructSummary summary;
  double contact_rms_m = NAN;
};

// Reconstructs `log` with the batch smoother and the calibration states
// `states`, with its ground truth.
Outcome ReconstructCalibrated(const std::string& log, const std::string& states) {
  Outcome r;
  testing::TempDir out("recon_calib");
  ReconstructOptions o;
  o.log_dir = log;
  o.output_dir = out.str();
  o.write_report = false;
  o.poses = PoseMode::kBatch;
  io::LogInfo info;
  std::string error;
  EXPECT_TRUE(io::ReadLogInfo(log, &info, &error)) << error;
  EXPECT_TRUE(ResolveConfig(info, "", {}, &o.config, &error)) << error;
  o.calibrate = states;
  auto evaluator =
      evaluation::ReconstructionEvaluator::ForLog(log, o.config.tip.radius_m, &error);
  EXPECT_TRUE(evaluator) << error;
  o.evaluator = evaluator.get();
  EXPECT_TRUE(Reconstruct(o, &r.summary)) << r.summary.error;
  EXPECT_EQ(r.summary.estimator.used, PoseMode::kBatch) << r.summary.estimator.warning;
  r.contact_rms_m = r.summary.accuracy.contacts.error.rms;
  std::printf("%s [%s]: contact RMS %.3f mm, %d contact factors, solve %.2f s\n",
              log.c_str(), states.c_str(), r.contact_rms_m * 1e3,
              r.summary.estimator.contact_factors, r.summary.estimator.solve_seconds);
  for (const estimation::CalibrationEstimate& e :
       r.summary.estimator.calibration.estimates)
    std::printf("  %s = %.6g ± %.3g (prior %.4g ± %.3g) %s\n", e.name.c_str(), e.value,
                e.std, e.prior, e.prior_std,
                e.observable ? "observed" : "NOT OBSERVABLE");
  return r;
}

// The log's config and smoother input, with the contacts localised under
// that config (as reconstruct's first pass collects them).
void LocalisedInput(const std::string& dir, config::SystemConfig* config,
                    estimation::SmootherInput* in) {
  io::LogInfo info;
  std::string error;
  ASSERT_TRUE(io::ReadLogInfo(dir, &info, &error)) << error;
  ASSERT_TRUE(ResolveConfig(info, "", {}, config, &error)) << error;
  ASSERT_TRUE(estimation::ReadSmootherInput(dir, in, &error)) << error;
  LocaliseLogOptions lo;
  lo.log_dir = dir;
  lo.config = *config;
  lo.on_frame = [in](const contact::FrameResult& f) {
    estimation::ContactMeasurement c;
    if (estimation::ContactFromFrame(f, &c)) in->contacts.push_back(c);
  };
  LocaliseLogSummary ls;
  ASSERT_TRUE(LocaliseLog(lo, &ls));
}

const testing::ScenarioRun& Simulated(const std::vector<std::string>& overrides,
                                      const std::string& scenario = "calib_wall") {
  static std::map<std::string, testing::ScenarioRun> runs;
  std::string key = scenario;
  for (const std::string& s : overrides) key += "|" + s;
  auto it = runs.find(key);
  if (it == runs.end())
    it = runs.emplace(key, testing::RunScenario(scenario, overrides)).first;
  return it->second;
}

// 25 s of calib_wall or calib_yaw (25 s holds 450–550 contact frames), or
// `duration_s`, for a seed.
std::vector<std::string> Base(int seed, int duration_s = 25) {
  return {"duration_s=" + std::to_string(duration_s), "seed=" + std::to_string(seed)};
}

struct Expected {
  const char* estimate;  // CalibrationEstimate name
  double truth;
  double tolerance;     // the bound on |estimate − truth|
  bool within_3_sigma;  // also |estimate − truth| < 3σ
};

struct Recovery {
  Outcome clean, uncalibrated, calibrated;
};

// Simulates `duration_s` of calib_wall with `effect` and without;
// reconstructs the clean log without calibration, the other without and with
// the calibration `states`, and checks each expected estimate.
Recovery ExpectRecovered(const char* states, const std::vector<std::string>& effect,
                         const std::vector<Expected>& expected, int seed,
                         const std::string& scenario = "calib_wall",
                         int duration_s = 25) {
  Recovery r;
  SCOPED_TRACE(scenario + " " + states + " seed " + std::to_string(seed));
  const testing::ScenarioRun& clean = Simulated(Base(seed, duration_s), scenario);
  std::vector<std::string> overrides = Base(seed, duration_s);
  overrides.insert(overrides.end(), effect.begin(), effect.end());
  const testing::ScenarioRun& run = Simulated(overrides, scenario);
  EXPECT_TRUE(clean.ok && run.ok) << clean.error << run.error;
  if (!clean.ok || !run.ok) return r;
  r.clean = ReconstructCalibrated(clean.dir, "none");
  r.uncalibrated = ReconstructCalibrated(run.dir, "none");
  r.calibrated = ReconstructCalibrated(run.dir, states);
  EXPECT_TRUE(r.calibrated.summary.estimator.calibration.covariance_ok);
  // The poses keep their covariance with the calibration blocks in the
  // problem (held in it: the poses' covariance given the calibration).
  EXPECT_TRUE(r.calibrated.summary.estimator.covariance_ok)
      << r.calibrated.summary.estimator.warning;
  for (const Expected& x : expected) {
    SCOPED_TRACE(x.estimate);
    const estimation::CalibrationEstimate* e =
        r.calibrated.summary.estimator.calibration.Find(x.estimate);
    EXPECT_NE(e, nullptr);
    if (e == nullptr) continue;
    EXPECT_TRUE(e->observable);
    EXPECT_LT(std::abs(e->value - x.truth), x.tolerance);
    if (x.within_3_sigma) EXPECT_LT(std::abs(e->value - x.truth), 3 * e->std);
  }
  return r;
}

// 8 ms on 40 s of calib_yaw (the heading turns every 0.1 m along the wall:
// the tip moves along the wall normal at up to 0.3 m/s at a fixed motor
// angle). The first pass, from contacts localised at the configured instant,
// comes out short; the delay beyond 3σ re-localises them and a second pass
// gives 7.29 ± 0.30, 8.51 ± 0.31, 7.86 ± 0.32 ms on seeds 1–3 (7.40, 8.52,
// 7.97 before the gyro-driven detector: the clean logs' own −0.71 ± 0.34,
// +0.55 ± 0.30, −0.24 ± 0.31 ms added to 8 ms). On
// seeds 1–16 the estimates scatter by 0.37 ms against σ 0.29–0.41 ms about
// 7.95 ms (−0.05 ± 0.08 ms): noise, not a bias. With 25 s (σ 0.40–0.59 ms,
// scatter 0.48 ms on seeds 1–8) seed 1 gave 6.98 ms, outside 1 ms; 40 s is
// what 1 ms = 3σ asks (calib_yaw.yaml says why not faster motion). The
// contact error returns to 0.93, 0.93, 0.96 mm against the clean logs' 0.92,
// 0.93, 0.96. Asserted: the 1 ms and 3σ, σ ≤ 0.45 ms (the largest of
// 16 seeds 0.41 ms), the contact error within 10 % of clean.
TEST(BatchCalibration, RecoversTheTimeOffset) {
  for (int seed : {1, 2, 3}) {
    const Recovery r = ExpectRecovered(
        "time_offset",
        {"effects.time_offset.enabled=true", "effects.time_offset.value=0.008"},
        {{"time_offset_s", 0.008, 0.001, true}}, seed, "calib_yaw", 40);
    const estimation::CalibrationEstimate* e =
        r.calibrated.summary.estimator.calibration.Find("time_offset_s");
    if (e != nullptr) EXPECT_LE(e->std, 0.45e-3);
    EXPECT_LT(r.calibrated.contact_rms_m, 1.1 * r.clean.contact_rms_m);
  }
}

// 1.1 on calib_wall. The rod's elastica stiffens (Γ / (c ψ) ≈ 1 + 0.15 ψ²,
// +0.9 % at ψ 0.25): the localiser takes ψ from Γ through the elastica
// (model::RodStatics::DeflectionFromMoment) and the calibrated contact factor
// applies the stiffness to the moment (ElasticaChordFromLinear); with ψ = Γ / c
// the clean logs' stiffness came out 1.0094, 1.0085 (outside σ 0.002) and 1.1
// gave 1.1087, 1.1088. Now seeds 1, 2: 1.0986, 1.0992 ± 0.0019 and a contact
// error of 0.85, 0.87 mm against the clean logs' 0.91, 0.95 (7.3 mm
// uncalibrated). Asserted: the 2 %, within 3σ, and the contact error
// within 10 % of clean.
TEST(BatchCalibration, RecoversTheStiffnessScale) {
  for (int seed : {1, 2}) {
    const Recovery r = ExpectRecovered(
        "stiffness_scale",
        {"effects.stiffness_scale.enabled=true", "effects.stiffness_scale.value=1.1"},
        {{"stiffness_scale", 1.1, 0.022, true}}, seed);
    EXPECT_LT(r.calibrated.contact_rms_m, 1.1 * r.clean.contact_rms_m);
  }
}

// p_BM (0.05, 0.02, 0.03) m from the motion capture and the IMU on 80 s of
// calib_yaw (both depths; the heading turns by ±0.17 rad every 0.1 m):
// (49.999, 19.956, 30.008), (49.648, 19.815, 29.862), (49.942, 19.951,
// 30.074) ± (0.46, 0.46, 0.10) mm on seeds 1–3 (25 s: σ 0.79 mm in x, y). A
// lever-arm error δ moves every pose by R δ, and nothing else is lost: on
// seeds 1–6 the contact error is √(clean² + |δ|²) to 2 % (0.932, 1.021,
// 0.947 mm against the clean logs' 0.932, 0.947, 0.943 and |δ| 0.05, 0.42,
// 0.11 mm; 62 mm uncalibrated). Within 10 % of clean needs |δ| ≲ 0.44 mm:
// seeds 1–4 and 6 (1.00–1.08), not seed 5 (δx −0.77 mm, 1.7σ: 1.26); at 25 s
// none of seeds 1–3 (1.15–1.87). Asserted: 5 mm and 3σ, and the contact
// error within 3 % of √(clean² + |δ|²) (the physics of what δ costs). Within
// 10 % of clean is not asserted: it holds only while |δ| ≲ 0.44 mm, i.e. on
// the luck of the seed (seed 2 is at 1.100 with the gyro-driven detector:
// 1.037 against 0.943 mm).
TEST(BatchCalibration, RecoversTheLeverArm) {
  const Eigen::Vector3d truth_m(0.05, 0.02, 0.03);
  for (int seed : {1, 2, 3}) {
    const Recovery r = ExpectRecovered("mocap_lever_arm",
                                       {"effects.mocap_lever_arm.enabled=true",
                                        "effects.lever_arm_m=[0.05, 0.02, 0.03]"},
                                       {{"lever_arm_x_m", 0.05, 0.005, true},
                                        {"lever_arm_y_m", 0.02, 0.005, true},
                                        {"lever_arm_z_m", 0.03, 0.005, true}},
                                       seed, "calib_yaw", 80);
    const estimation::CalibrationResult& c = r.calibrated.summary.estimator.calibration;
    Eigen::Vector3d delta_m = Eigen::Vector3d::Constant(NAN);
    int a = 0;
    for (const char* name : {"lever_arm_x_m", "lever_arm_y_m", "lever_arm_z_m"}) {
      const estimation::CalibrationEstimate* e = c.Find(name);
      if (e != nullptr) delta_m[a] = e->value - truth_m[a];
      ++a;
    }
    EXPECT_LT(r.calibrated.contact_rms_m, 0.1 * r.uncalibrated.contact_rms_m);
    EXPECT_LT(r.calibrated.contact_rms_m,
              1.03 * std::hypot(r.clean.contact_rms_m, delta_m.norm()));
  }
}

// The lever arm in the one calibrating solve, with the contacts. The motion
// capture sees p_BM only through the attitude's changes (p_M = p_B + R p_BM:
// a constant body-frame shift of p_B is p_BM's), and so do the contacts (a
// shift R δ of every pose moves a tap's tips alike, which its patch's offset
// takes). On 80 s of calib_yaw with p_BM (50, 20, 30) mm (seed 1; its
// heading turns by ±0.17 rad every 0.1 m): 50.091, 19.979, 30.008 ± 0.441,
// 0.458, 0.097 mm, against 50.029, 19.968, 30.008 ± 0.458, 0.458, 0.097 mm
// from the motion capture and the IMU alone (seeds 2, 3: 0.13 and 0.08 mm
// apart in x). Asserted: each axis within 1σ of the truth and within 0.5σ
// of the solve without the contacts (the contacts' share of the information
// is 7 % in x: a consistent shift would be ≈ 0.3σ), the solve converged
// within 4 iterations at the configured tolerance (measured 3).
TEST(BatchCalibration, LeverArmWithTheContactsAgreesWithTheMotionCaptureAlone) {
  const Eigen::Vector3d truth_m(0.05, 0.02, 0.03);
  std::vector<std::string> overrides = Base(1, 80);
  overrides.push_back("effects.mocap_lever_arm.enabled=true");
  overrides.push_back("effects.lever_arm_m=[0.05, 0.02, 0.03]");
  const testing::ScenarioRun& run = Simulated(overrides, "calib_yaw");
  ASSERT_TRUE(run.ok) << run.error;
  config::SystemConfig system;
  estimation::SmootherInput input;
  ASSERT_NO_FATAL_FAILURE(LocalisedInput(run.dir, &system, &input));
  estimation::BatchSmoother::Options o =
      estimation::BatchSmoother::Options::FromConfig(system);
  o.covariance_method =
      estimation::BatchSmoother::Options::CovarianceMethod::kBlockTridiagonal;
  std::string error;
  ASSERT_TRUE(o.calibration.SetStates("mocap_lever_arm", &error)) << error;
  estimation::CalibratingSolve joint;
  ASSERT_TRUE(estimation::SolveCalibrating(o, system, input, {}, &joint, &error))
      << error;
  ASSERT_TRUE(joint.solved) << joint.summary.message;
  EXPECT_TRUE(joint.summary.converged);
  EXPECT_LE(joint.summary.iterations, 4);
  EXPECT_GT(joint.summary.patch_turns_held, 0);
  estimation::SmootherInput no_contacts = input;
  no_contacts.contacts.clear();
  estimation::BatchSmoother::Options lo = o;
  lo.ApplyCalibrationSolveSettings();
  estimation::BatchSmoother alone(lo);
  estimation::BatchSmoother::Summary as;
  ASSERT_TRUE(alone.Solve(no_contacts, &as)) << as.message;
  ASSERT_TRUE(joint.summary.calibration.covariance_ok && as.calibration.covariance_ok);
  int a = 0;
  for (const char* name : {"lever_arm_x_m", "lever_arm_y_m", "lever_arm_z_m"}) {
    SCOPED_TRACE(name);
    const estimation::CalibrationEstimate* e = joint.summary.calibration.Find(name);
    const estimation::CalibrationEstimate* m = as.calibration.Find(name);
    ASSERT_TRUE(e != nullptr && m != nullptr);
    std::printf("  %s: %.3f ± %.3f mm with the contacts, %.3f ± %.3f mm without\n", name,
                e->value * 1e3, e->std * 1e3, m->value * 1e3, m->std * 1e3);
    EXPECT_TRUE(e->observable);
    EXPECT_LT(std::abs(e->value - truth_m[a]), e->std);
    EXPECT_LT(std::abs(e->value - m->value), 0.5 * e->std);
    ++a;
  }
}

// Options::Contact::hold_line_patch_turn, which ApplyCalibrationSolveSettings
// sets with any state: a patch touched along one line (the fit's tilt σ above
// 0.03 rad, not point-like) keeps its normal's turn about that line and tilts
// only about the in-plane axis across it, a = n₀ × u (u the larger axis of
// its contacts' spread). On 25 s of clean calib_wall (seed 1) with every
// state: the patches so held are those line patches (5 of 7), each solved
// normal keeps n · a = 0 to rounding (1e-9) while its slope along the line is
// solved (at least one turns by more than 1e-4 rad), and the solve converges
// in at most 3 iterations at the configured 1e-4 (measured 2) and in at most
// 6 at 1e-12 (measured 4; the 40 s log with the turn free took 77), its
// observed states within 0.1σ of the converged ones (measured ≤ 0.02σ).
TEST(BatchCalibration, LinePatchesKeepTheirTurnAboutTheirLineInACalibratingSolve) {
  const testing::ScenarioRun& clean = Simulated(Base(1));
  ASSERT_TRUE(clean.ok) << clean.error;
  config::SystemConfig system;
  estimation::SmootherInput input;
  ASSERT_NO_FATAL_FAILURE(LocalisedInput(clean.dir, &system, &input));
  ASSERT_FALSE(input.contacts.empty());
  estimation::BatchSmoother::Options o =
      estimation::BatchSmoother::Options::FromConfig(system);
  o.covariance_method =
      estimation::BatchSmoother::Options::CovarianceMethod::kBlockTridiagonal;
  std::string error;
  ASSERT_TRUE(o.calibration.SetStates("all", &error)) << error;
  o.ApplyCalibrationSolveSettings();
  ASSERT_TRUE(o.contact.hold_line_patch_turn);
  ASSERT_FALSE(o.contact.hold_line_patch_normals);  // not with the encoder zero
  estimation::BatchSmoother s(o);
  estimation::BatchSmoother::Summary ss;
  ASSERT_TRUE(s.Solve(input, &ss)) << ss.message;
  EXPECT_TRUE(ss.converged);
  EXPECT_LE(ss.iterations, 3);
  ASSERT_EQ(ss.contacts_unused, 0);
  // The patches as the smoother makes them: associated in time order,
  // merged at each new tap and at the end.
  estimation::WallPatchMap map(o.contact.patches);
  int last_tap = input.contacts.front().tap;
  for (const estimation::ContactMeasurement& c : input.contacts) {
    if (c.tap != last_tap) map.MergeConsistent();
    last_tap = c.tap;
    map.Add(c.p_WC, c.cov_W, c.normal_W);
  }
  map.MergeConsistent();
  ASSERT_EQ(map.patches().size(), s.patches().size());
  const double prior_std = o.contact.patches.normal_prior_std_rad;
  int line = 0, moved = 0;
  for (size_t j = 0; j < map.patches().size(); ++j) {
    const estimation::WallPatch& start = map.patches()[j];
    if (estimation::IsPointLike(start, prior_std)) continue;
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> tilt(
        start.covariance.topLeftCorner<2, 2>());
    if (tilt.eigenvalues().maxCoeff() <= 0.03 * 0.03) continue;
    ++line;
    Eigen::Vector3d t1, t2;
    estimation::TangentBasis(start.n_W, &t1, &t2);
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> spread(
        0.5 * (start.spread_m2 + start.spread_m2.transpose()));
    const Eigen::Vector2d e = spread.eigenvectors().col(1);
    const Eigen::Vector3d u = e[0] * t1 + e[1] * t2;
    const Eigen::Vector3d a = start.n_W.cross(u).normalized();
    const Eigen::Vector3d& n = s.patches()[j].n_W;
    SCOPED_TRACE("patch " + std::to_string(j));
    EXPECT_LT(std::abs(n.dot(a)), 1e-9);
    if (std::acos(std::min(1.0, n.dot(start.n_W))) > 1e-4) ++moved;
  }
  EXPECT_GT(line, 0);
  EXPECT_EQ(line, ss.patch_turns_held);
  EXPECT_GT(moved, 0);
  estimation::BatchSmoother::Options tight = o;
  tight.function_tolerance = 1e-12;
  estimation::BatchSmoother t(tight);
  estimation::BatchSmoother::Summary ts;
  ASSERT_TRUE(t.Solve(input, &ts)) << ts.message;
  EXPECT_TRUE(ts.converged);
  EXPECT_LE(ts.iterations, 6);
  std::printf("  %d line patches held of %d, %d turned; %d iterations, %d at 1e-12\n",
              line, ss.patches, moved, ss.iterations, ts.iterations);
  ASSERT_TRUE(ss.calibration.covariance_ok);
  for (const estimation::CalibrationEstimate& e : ss.calibration.estimates) {
    if (!e.observable) continue;
    SCOPED_TRACE(e.name);
    const estimation::CalibrationEstimate* f = ts.calibration.Find(e.name);
    ASSERT_NE(f, nullptr);
    std::printf("  %s: %.6g at 1e-4, %.6g at 1e-12 (%.3f σ)\n", e.name.c_str(), e.value,
                f->value, std::abs(e.value - f->value) / e.std);
    EXPECT_LT(std::abs(e.value - f->value), 0.1 * e.std);
  }
}

// estimation::SolveCalibrating, the sequence reconstruct and the bench run,
// on 25 s of clean calib_wall (seed 1) with every state: one solve with the
// contacts (the line patches' turn held), no further pass without a
// re-localiser; with one, the observed stiffness re-localises once with the
// first pass's estimate applied (the zero and delay stay: not beyond 2σ and
// 3σ on a clean log), and the totals are the second pass's. Asserted: the
// lever arm within 3σ of the configured zero, one relocalisation with
// stiffness_scale switched on at the first estimate, solve_seconds the
// solve's.
TEST(BatchCalibration, SolveCalibratingRunsOneSolveThenTheContactPasses) {
  const testing::ScenarioRun& clean = Simulated(Base(1));
  ASSERT_TRUE(clean.ok) << clean.error;
  io::LogInfo info;
  std::string error;
  ASSERT_TRUE(io::ReadLogInfo(clean.dir, &info, &error)) << error;
  config::SystemConfig system;
  ASSERT_TRUE(ResolveConfig(info, "", {}, &system, &error)) << error;
  // The contacts as reconstruct collects them (on the motion capture).
  auto localise = [&](const config::SystemConfig& c,
                      std::vector<estimation::ContactMeasurement>* contacts,
                      std::string* e) {
    LocaliseLogOptions lo;
    lo.log_dir = clean.dir;
    lo.config = c;
    lo.on_frame = [contacts](const contact::FrameResult& f) {
      estimation::ContactMeasurement m;
      if (estimation::ContactFromFrame(f, &m)) contacts->push_back(m);
    };
    LocaliseLogSummary ls;
    if (!LocaliseLog(lo, &ls)) {
      *e = ls.error;
      return false;
    }
    return true;
  };
  estimation::SmootherInput input;
  ASSERT_TRUE(estimation::ReadSmootherInput(clean.dir, &input, &error)) << error;
  ASSERT_TRUE(localise(system, &input.contacts, &error)) << error;
  estimation::BatchSmoother::Options o =
      estimation::BatchSmoother::Options::FromConfig(system);
  o.covariance_method =
      estimation::BatchSmoother::Options::CovarianceMethod::kBlockTridiagonal;
  ASSERT_TRUE(o.calibration.SetStates("all", &error)) << error;

  estimation::CalibratingSolve one;
  ASSERT_TRUE(estimation::SolveCalibrating(o, system, input, {}, &one, &error)) << error;
  ASSERT_TRUE(one.solved) << one.summary.message;
  EXPECT_FALSE(one.passes_run);
  EXPECT_EQ(one.states, o.calibration.StatesString());
  EXPECT_DOUBLE_EQ(one.solve_seconds, one.summary.solve_time_s);
  EXPECT_GT(one.summary.patch_turns_held, 0);
  for (const char* name : {"lever_arm_x_m", "lever_arm_y_m", "lever_arm_z_m"}) {
    SCOPED_TRACE(name);
    const estimation::CalibrationEstimate* e = one.summary.calibration.Find(name);
    ASSERT_NE(e, nullptr);
    EXPECT_TRUE(e->observable);
    EXPECT_LT(std::abs(e->value - e->prior), 3 * e->std);
  }
  const estimation::CalibrationEstimate* s1 =
      one.summary.calibration.Find("stiffness_scale");
  ASSERT_NE(s1, nullptr);
  ASSERT_TRUE(s1->observable);

  int relocalised = 0;
  double scale_seen = NAN;
  estimation::RelocaliseContacts counting =
      [&](const config::SystemConfig& c, std::vector<estimation::ContactMeasurement>* m,
          std::string* e) {
        ++relocalised;
        scale_seen =
            c.model.stiffness_scale.enabled ? c.model.stiffness_scale.value : NAN;
        EXPECT_EQ(c.motor.zero_ticks, system.motor.zero_ticks);
        return localise(c, m, e);
      };
  estimation::CalibratingSolve two;
  ASSERT_TRUE(estimation::SolveCalibrating(o, system, input, counting, &two, &error))
      << error;
  ASSERT_TRUE(two.solved);
  EXPECT_TRUE(two.passes_run);
  EXPECT_EQ(relocalised, 1);
  EXPECT_EQ(two.passes, 2);
  EXPECT_TRUE(two.converged);
  EXPECT_DOUBLE_EQ(scale_seen, s1->value);
  const estimation::CalibrationEstimate* s2 =
      two.summary.calibration.Find("stiffness_scale");
  ASSERT_NE(s2, nullptr);
  EXPECT_LT(std::abs(s2->value - 1.0), 3 * s2->std);
}

// 3 ticks (4.602 mrad, the simulator's offsets are whole ticks; the nearest
// to 5 mrad). On one plane over a narrow sweep the encoder zero turns the chord: nearly a
// translation of every tip along the normal, which the patches' offsets take
// (σ 3.2 mrad against the prior's 5). It is reported as not observable and
// the re-localisation keeps the configured zero: the contact error as
// without calibration to 3 % (2.82 against 2.78 mm: the calibrated factor
// takes ψ through the elastica, the plain one as Γ / c).
TEST(BatchCalibration, EncoderOffsetOnOnePlaneIsNotObservable) {
  const std::vector<std::string> effect = {"effects.encoder_offset.enabled=true",
                                           "effects.encoder_offset.value=3"};
  std::vector<std::string> overrides = Base(1);
  overrides.insert(overrides.end(), effect.begin(), effect.end());
  const testing::ScenarioRun& run = Simulated(overrides);
  ASSERT_TRUE(run.ok) << run.error;
  const Outcome uncalibrated = ReconstructCalibrated(run.dir, "none");
  const Outcome calibrated = ReconstructCalibrated(run.dir, "encoder_offset");
  const estimation::CalibrationEstimate* e =
      calibrated.summary.estimator.calibration.Find("encoder_offset_rad");
  ASSERT_NE(e, nullptr);
  EXPECT_FALSE(e->observable);
  EXPECT_GT(e->std, 0.5 * e->prior_std);
  EXPECT_NEAR(calibrated.contact_rms_m, uncalibrated.contact_rms_m,
              0.03 * uncalibrated.contact_rms_m);
}

// The encoder zero δθ turns the chord about the motor axis: a tip at lever l
// (the chord's reach along the wall, √(L² − D²) at the axis's distance D)
// moves along the wall normal by δθ·l. A patch's own turn and shift absorb
// any error affine in the contact's position along it, and the force
// direction (the line patches' held normal) turns with δθ, so δθ is seen
// only where one patch is touched with different levers at the same place.
// 3 ticks (4.602 mrad). calib_encoder (80 s) zig-zags between x = 0.58 m
// (lever 0.26 m) and x = 0.785 m (0.39 m; the wall at x = 1 m) every 0.1 m
// along it: seeds
// 1–3 5.96, 6.46, 4.64 ± 1.03, 1.08, 1.21 mrad (1.3, 1.7, 0.03σ) in one
// pass; with reconstruct's passes over whole ticks 5.45, 6.35, 5.22 ± 1.10,
// 1.06, 1.04 (0.8, 1.6, 0.6σ). calib_yaw (80 s; its weave changes the lever
// by 0.05 m): 5.46, 4.58, 5.31 ± 2.24, 2.30, 2.10 mrad in one pass (seed 1
// with the passes 6.18 ± 2.23); with the line patches' normals held at their force
// direction it gave −3.13, 2.27, 5.53 with σ 1.80 (the information
// matrix's), seed 1 4.3σ off. Asserted: observed and within 3σ of the truth
// for the reported σ and for the information matrix's alone (which decides
// observability; the held normals failed it on calib_yaw seed 1), σ ≤ 1.4
// mrad on calib_encoder (the largest 1.21). The 1 mrad needs σ ≈
// 0.3 mrad: the zig-zag changes the lever with the place along the wall, and
// the patches' turn takes all but 0.02–0.03 m RMS of it; the mirrored levers
// of calib_encoder_mirror leave 0.3 m
// (EncoderZeroWithinOneMradFromTheMirroredLevers). A log whose levers do not
// vary on a patch does not observe it
// (EncoderOffsetOnOnePlaneIsNotObservable).
// Where σ exceeds a quarter tick (calib_encoder, σ ≈ 1.1 mrad against a
// 1.53 mrad tick) a clean log's estimate rounds to a tick about half the
// time: only an estimate beyond 2σ moves the zero, so a clean log keeps one
// pass, its zero and no warning (seeds 1, 2: 1.65 ± 1.08 and 2.09 ± 1.06
// mrad, 1.5 and 1.97σ; the old rule, the nearest tick, moved seed 2's zero
// by one. calib_encoder reads the zero 1–2 mrad high, with the 3-tick
// effect too: seed 2 lies close to the rule).
TEST(BatchCalibration, CleanLogKeepsItsEncoderZeroWhereSigmaExceedsAQuarterTick) {
  for (int seed : {1, 2}) {
    SCOPED_TRACE("calib_encoder seed " + std::to_string(seed));
    const testing::ScenarioRun& clean = Simulated(Base(seed, 80), "calib_encoder");
    ASSERT_TRUE(clean.ok) << clean.error;
    const Outcome r = ReconstructCalibrated(clean.dir, "encoder_offset");
    const estimation::CalibrationEstimate* e =
        r.summary.estimator.calibration.Find("encoder_offset_rad");
    ASSERT_NE(e, nullptr);
    EXPECT_TRUE(e->observable);
    EXPECT_LT(std::abs(e->value), 3 * e->std);
    EXPECT_EQ(r.summary.estimator.calibration_passes, 1);
    EXPECT_TRUE(r.summary.estimator.calibration_converged);
    EXPECT_EQ(r.summary.estimator.warning, "");
  }
}

TEST(BatchCalibration, EncoderOffsetObservedWhereAPatchSeesDifferentLevers) {
  const double truth_rad = 3 * 2 * M_PI / 4096;
  struct Case {
    const char* scenario;
    int seed;
  };
  for (const Case& c : {Case{"calib_encoder", 1}, Case{"calib_encoder", 2},
                        Case{"calib_encoder", 3}, Case{"calib_yaw", 1}}) {
    SCOPED_TRACE(std::string(c.scenario) + " seed " + std::to_string(c.seed));
    std::vector<std::string> overrides = Base(c.seed, 80);
    overrides.push_back("effects.encoder_offset.enabled=true");
    overrides.push_back("effects.encoder_offset.value=3");
    const testing::ScenarioRun& run = Simulated(overrides, c.scenario);
    ASSERT_TRUE(run.ok) << run.error;
    const Outcome r = ReconstructCalibrated(run.dir, "encoder_offset");
    const estimation::CalibrationEstimate* e =
        r.summary.estimator.calibration.Find("encoder_offset_rad");
    ASSERT_NE(e, nullptr);
    EXPECT_TRUE(e->observable);
    EXPECT_LT(std::abs(e->value - truth_rad), 3 * e->std);
    EXPECT_LT(std::abs(e->value - truth_rad), 3 * e->model_std);
    if (std::string(c.scenario) == "calib_encoder") EXPECT_LE(e->std, 1.4e-3);
  }
}

// The encoder-zero procedure of docs/calibration.md, as `reconstruct
// --calibrate encoder_offset` runs it, on calib_encoder_mirror
// (180 s, 49 taps): the same 0.4 m of wall tapped with chord levers +0.385
// and −0.385 m, twice, 0.29–0.31 m RMS of lever left after the patches'
// offset and turn (calib_encoder: 0.02–0.03 m). One pass with the 3-tick
// zero (4.602 mrad) comes out short, 2.46, 2.74, 2.56 ± 0.34, 0.30, 0.42
// mrad on seeds 1–3: the two legs' contacts, localised with the configured
// zero, lie 2 δθ l = 3.5 mm apart along the normal, beyond the patches'
// association gate, and fall on different patches. So the zero is
// corrected in whole ticks (at least one while the estimate is beyond 2σ
// of zero: seed 1's second pass read 0.70 ± 0.13 mrad with 1.53 left) and
// calibrated again until the correction rounds to no tick: seeds 1–3 4.55 ±
// 0.16, 4.61 ± 0.23, 4.63 ± 0.15 mrad in 3 passes each (seeds 4–6: 4.59,
// 4.53, 4.66 in 4, 3, 3), contact error 0.954, 0.904, 0.948 mm against the
// clean logs' 0.954, 0.903, 0.947. At the right zero the log is the clean
// one: seeds 1–12 σ 0.13–0.23 mrad, 11 within 1.2σ of zero, seed 8 at 3.7σ
// (+0.70 mrad). Asserted: the 1 mrad and 3σ on the total (the
// applied ticks plus the last pass's estimate), σ ≤ 0.3 mrad (the largest of
// 12 seeds 0.23; at 0.3, 1 mrad is 3.3σ), the procedure converged (within 6
// passes, no zero tried twice, more than one), observed, and the contact error
// within 10 % of the clean log's (a residual of 0.3 mrad moves a tip by
// 0.15 mm at L = 0.49 m, 1 % in quadrature on 0.95 mm).
TEST(BatchCalibration, EncoderZeroWithinOneMradFromTheMirroredLevers) {
  const double tick_rad = 2 * M_PI / 4096;
  const double truth_rad = 3 * tick_rad;
  for (int seed : {1, 2, 3}) {
    SCOPED_TRACE("calib_encoder_mirror seed " + std::to_string(seed));
    const testing::ScenarioRun& clean =
        Simulated(Base(seed, 180), "calib_encoder_mirror");
    std::vector<std::string> overrides = Base(seed, 180);
    overrides.push_back("effects.encoder_offset.enabled=true");
    overrides.push_back("effects.encoder_offset.value=3");
    const testing::ScenarioRun& run = Simulated(overrides, "calib_encoder_mirror");
    ASSERT_TRUE(clean.ok && run.ok) << clean.error << run.error;
    const Outcome reference = ReconstructCalibrated(clean.dir, "none");
    // The clean log: its estimate within 2σ of zero moves no tick.
    const Outcome clean_calibrated = ReconstructCalibrated(clean.dir, "encoder_offset");
    EXPECT_EQ(clean_calibrated.summary.estimator.calibration_passes, 1);
    EXPECT_TRUE(clean_calibrated.summary.estimator.calibration_converged);
    const Outcome last = ReconstructCalibrated(run.dir, "encoder_offset");
    const estimation::CalibrationEstimate* e =
        last.summary.estimator.calibration.Find("encoder_offset_rad");
    ASSERT_NE(e, nullptr);
    const int passes = last.summary.estimator.calibration_passes;
    std::printf("  seed %d: %d passes, total %.3f ± %.3f mrad\n", seed, passes,
                e->value * 1e3, e->std * 1e3);
    EXPECT_TRUE(e->observable);
    EXPECT_TRUE(last.summary.estimator.calibration_converged);
    EXPECT_GE(passes, 2);  // One pass is short by 4.8–6.4σ (above).
    EXPECT_LE(passes, 6);
    EXPECT_LT(std::abs(e->value - truth_rad), 1e-3);
    EXPECT_LT(std::abs(e->value - truth_rad), 3 * e->std);
    EXPECT_LE(e->std, 0.3e-3);
    EXPECT_LT(last.contact_rms_m, 1.1 * reference.contact_rms_m);
  }
}

// Without an effect every observed estimate is consistent with its nominal
// value (3σ): seeds 1, 2 (the totals after the re-localised pass) stiffness
// 0.9999, 0.9987 ± 0.0022, time −0.5, 1.6 ± 1.4 ms, lever arm (2.4, 3.5,
// 0.16), (−1.4, 1.7, −0.10) ± (2.4, 2.6, 0.17) mm.
TEST(BatchCalibration, CleanLogGivesNominalEstimates) {
  for (int seed : {1, 2}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    const testing::ScenarioRun& clean = Simulated(Base(seed));
    ASSERT_TRUE(clean.ok) << clean.error;
    const Outcome r = ReconstructCalibrated(clean.dir, "all");
    const estimation::CalibrationResult& c = r.summary.estimator.calibration;
    ASSERT_TRUE(c.covariance_ok);
    int observed = 0;
    for (const estimation::CalibrationEstimate& e : c.estimates) {
      // The σ reported is the larger of the model's and the sandwich's.
      EXPECT_GE(e.std, e.model_std) << e.name;
      if (!e.observable) continue;
      ++observed;
      EXPECT_LT(std::abs(e.value - e.prior), 3 * e.std) << e.name;
    }
    // Stiffness, time offset and the three lever-arm axes.
    EXPECT_GE(observed, 5);
  }
}

// The calibration covariance by the Schur complement along the keyframe
// chain (CalibrationOptions::CovarianceMethod::kSchur, the default) against
// the sparse LDLT of the whole information matrix, on 25 s of calib_wall with
// every state (stiffness, encoder zero, time offset, lever arm, the Mz
// zero's knots; 22 patches): the same solve, so the same values, and both
// σ (the model's and the sandwich's) to 1e-6 relative (the two are the same
// inverse in another elimination order: they agree to ~1e-12; a wrong block
// or a missed coupling moves σ by far more than 1e-6).
TEST(BatchCalibration, SchurCovarianceEqualsTheSparseFactorisation) {
  const testing::ScenarioRun& run = Simulated(Base(1));
  ASSERT_TRUE(run.ok) << run.error;
  std::string error;
  config::SystemConfig config;
  estimation::SmootherInput in;
  ASSERT_NO_FATAL_FAILURE(LocalisedInput(run.dir, &config, &in));
  ASSERT_GT(in.contacts.size(), 100u);
  estimation::BatchSmoother::Options o =
      estimation::BatchSmoother::Options::FromConfig(config);
  ASSERT_TRUE(o.calibration.SetStates("all", &error)) << error;
  o.compute_covariance = false;  // the poses' covariance is not compared
  estimation::BatchSmoother::Summary schur, sparse;
  estimation::BatchSmoother a(o);
  ASSERT_TRUE(a.Solve(in, &schur)) << schur.message;
  o.calibration.covariance_method =
      estimation::CalibrationOptions::CovarianceMethod::kSparseLDLT;
  estimation::BatchSmoother b(o);
  ASSERT_TRUE(b.Solve(in, &sparse)) << sparse.message;
  ASSERT_TRUE(schur.calibration.covariance_ok) << schur.calibration.covariance_message;
  ASSERT_TRUE(sparse.calibration.covariance_ok) << sparse.calibration.covariance_message;
  // The comparison means something only if the default path did not fall
  // back to the sparse factorisation.
  EXPECT_EQ(schur.calibration.covariance_method, "schur");
  EXPECT_EQ(sparse.calibration.covariance_method, "sparse_ldlt");
  ASSERT_EQ(schur.calibration.estimates.size(), sparse.calibration.estimates.size());
  EXPECT_EQ(schur.calibration.estimates.size(), 9u);
  for (size_t i = 0; i < schur.calibration.estimates.size(); ++i) {
    const estimation::CalibrationEstimate& x = schur.calibration.estimates[i];
    const estimation::CalibrationEstimate& y = sparse.calibration.estimates[i];
    SCOPED_TRACE(x.name);
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.value, y.value);
    EXPECT_EQ(x.observable, y.observable);
    EXPECT_GT(y.model_std, 0.0);
    EXPECT_NEAR(x.model_std / y.model_std, 1.0, 1e-6);
    EXPECT_NEAR(x.std / y.std, 1.0, 1e-6);
  }
}

// Contact states without contacts in the smoother (--patch-radius 0): the
// log holds no information on them; they are reported as not observable
// with σ the prior's, and the lever arm (observed by the mocap and IMU) is.
TEST(BatchCalibration, StatesWithoutInformationAreNotObservable) {
  const testing::ScenarioRun& clean = Simulated(Base(1));
  ASSERT_TRUE(clean.ok) << clean.error;
  testing::TempDir out("recon_calib_unobs");
  ReconstructOptions o;
  o.log_dir = clean.dir;
  o.output_dir = out.str();
  o.write_report = false;
  o.poses = PoseMode::kBatch;
  o.patch_radius_m = 0;
  io::LogInfo info;
  std::string error;
  ASSERT_TRUE(io::ReadLogInfo(clean.dir, &info, &error)) << error;
  ASSERT_TRUE(ResolveConfig(info, "", {}, &o.config, &error)) << error;
  o.calibrate = "all";
  ReconstructSummary s;
  ASSERT_TRUE(Reconstruct(o, &s)) << s.error;
  const estimation::CalibrationResult& c = s.estimator.calibration;
  ASSERT_TRUE(c.covariance_ok);
  for (const char* name : {"stiffness_scale", "encoder_offset_rad", "time_offset_s",
                           "ft_bias_residual_drift_N_m_s"}) {
    const estimation::CalibrationEstimate* e = c.Find(name);
    ASSERT_NE(e, nullptr) << name;
    EXPECT_FALSE(e->observable) << name;
    // σ is the prior's to 1e-6 (nothing else constrains it).
    EXPECT_NEAR(e->std / e->prior_std, 1.0, 1e-6) << name;
  }
  for (const char* name : {"lever_arm_x_m", "lever_arm_y_m", "lever_arm_z_m"}) {
    const estimation::CalibrationEstimate* e = c.Find(name);
    ASSERT_NE(e, nullptr) << name;
    EXPECT_TRUE(e->observable) << name;
  }
}

}  // namespace
}  // namespace feeler::pipeline

namespace feeler::estimation {
namespace {

// The tracked zero's slope from synthetic free frames: a line of 3e-4 N·m/s
// over 20 s at 80 Hz with the filter's settling (rate σ 2e-3 → 3e-5 N·m/s in
// the first 2 s) and the zero off by 3 mN·m during it (the decoder's zero on a
// bent rod): the settled frames give the slope exactly (no noise), σ the
// filter's end variances over the span; 1.5 s of frames is too short.
TEST(TrackedFtBias, SlopeOfTheSettledZeroWithTheFiltersSigma) {
  std::vector<TrackedFtBiasSample> frames;
  for (int i = 0; i <= 1600; ++i) {
    const double t = i / 80.0;
    TrackedFtBiasSample s;
    s.stamp_ns = static_cast<int64_t>(std::llround(t * 1e9));
    const bool settled = t >= 2.0;
    s.b_N_m = 3e-4 * t + (settled ? 0.0 : 3e-3);
    s.b_var = 1e-8;
    s.rate_var = settled ? 9e-10 : 4e-6;
    frames.push_back(s);
  }
  const CalibrationEstimate e = TrackedFtBiasDrift(frames, 2e-3, 1e-5, 0.5);
  EXPECT_EQ(e.source, "contact_filter");
  EXPECT_TRUE(e.observable);
  EXPECT_NEAR(e.value, 3e-4, 1e-12);
  // σ² = (1e-8 + 1e-8) / 18² (no scatter about the line).
  EXPECT_NEAR(e.std, std::sqrt(2e-8) / 18.0, 1e-12);
  const std::vector<TrackedFtBiasSample> short_log(frames.begin() + 160,
                                                   frames.begin() + 280);
  const CalibrationEstimate s = TrackedFtBiasDrift(short_log, 2e-3, 1e-5, 0.5);
  EXPECT_FALSE(s.observable);
  EXPECT_DOUBLE_EQ(s.std, s.prior_std);
  // The total is the tracked rate: the batch's residual, even observed, is
  // reported beside it (the contacts are corrected by the filter's zero).
  CalibrationResult r;
  CalibrationEstimate residual;
  residual.name = "ft_bias_residual_drift_N_m_s";
  residual.observable = true;
  residual.value = 1.0;
  r.estimates.push_back(residual);
  AddTrackedFtBias(e, &r);
  const CalibrationEstimate* total = r.Find("ft_bias_drift_N_m_s");
  ASSERT_NE(total, nullptr);
  EXPECT_EQ(total->value, e.value);
  EXPECT_EQ(total->std, e.std);
}

}  // namespace
}  // namespace feeler::estimation

namespace feeler::pipeline {
namespace {

// The FT moment zero drifting at 3e-4 N·m/s (Mz, and F_y by b/L) on 25 s of
// calib_wall: the contact filter tracks it on the free frames and the
// drift it removed is the estimate (ft_bias_drift_N_m_s; the batch's knots,
// ft_bias_residual_*, see what it left: not observable on one plane).
// Seeds 1–3 gave 2.84, 2.90, 3.13e-4 ± 1.2e-5 N·m/s (−5.3, −3.5, +4.3 %,
// within 1.3σ; 1e-3: −1.9, −1.5, +0.9 %); the clean logs −1.5, −0.9, +1.2e-5
// ± 1.2e-5 (within 1.2σ); contact error 0.983, 0.984, 1.011 × the clean
// log's. Asserted on seed 1 (the farthest from the truth of the three): 3σ
// and 10 % (the σ is about 4 % of the rate), the contact error within 10 %
// of the clean log's, and the clean log within 3σ of zero.
TEST(BatchCalibration, RecoversTheFtBiasDriftTrackedByTheContactFilter) {
  const Recovery r = ExpectRecovered(
      "ft_bias_drift",
      {"effects.ft_bias_drift.enabled=true", "effects.ft_bias_drift.value=3e-4"},
      {{"ft_bias_drift_N_m_s", 3e-4, 3e-5, true}}, 1);
  const estimation::CalibrationEstimate* tracked =
      r.calibrated.summary.estimator.calibration.Find("ft_bias_tracked_drift_N_m_s");
  ASSERT_NE(tracked, nullptr);
  EXPECT_EQ(tracked->source, "contact_filter");
  EXPECT_LT(r.calibrated.contact_rms_m, 1.10 * r.clean.contact_rms_m);
  const Outcome clean = ReconstructCalibrated(Simulated(Base(1)).dir, "ft_bias_drift");
  const estimation::CalibrationEstimate* zero =
      clean.summary.estimator.calibration.Find("ft_bias_drift_N_m_s");
  ASSERT_NE(zero, nullptr);
  EXPECT_TRUE(zero->observable);
  EXPECT_LT(std::abs(zero->value), 3 * zero->std);
}

}  // namespace
}  // namespace feeler::pipeline

namespace feeler::pipeline {
namespace {

// The Mz zero's knots (one per ft_bias_knot_interval_s, 2 s) grow with the
// log, and only the first and the last are reported: the covariance computes
// those two columns of H⁻¹ (X is n × 2, n the tangent columns), not one per
// knot (n × knots dense, and the tap-clustered sandwich's update knots² per
// contact row: 2.3 GB and 25 s on 1200 s of pool_wall, 17 GB and 387 s on
// 1 h). Asserted on 100 s of calib_wall (51 knots): 2 columns, the knots'
// σ those of the sparse factorisation (which eliminates the interior knots
// with the rest, on the block graph's ordering) to 1e-6 relative.
TEST(BatchCalibration, FtBiasCovarianceComputesTwoColumnsWhateverTheKnots) {
  const testing::ScenarioRun& run = Simulated(Base(1, 100));
  ASSERT_TRUE(run.ok) << run.error;
  std::string error;
  config::SystemConfig config;
  estimation::SmootherInput in;
  ASSERT_NO_FATAL_FAILURE(LocalisedInput(run.dir, &config, &in));
  ASSERT_GT(in.contacts.size(), 400u);
  estimation::BatchSmoother::Options o =
      estimation::BatchSmoother::Options::FromConfig(config);
  ASSERT_TRUE(o.calibration.SetStates("ft_bias_drift", &error)) << error;
  o.compute_covariance = false;
  estimation::BatchSmoother::Summary schur, sparse;
  estimation::BatchSmoother a(o);
  ASSERT_TRUE(a.Solve(in, &schur)) << schur.message;
  o.calibration.covariance_method =
      estimation::CalibrationOptions::CovarianceMethod::kSparseLDLT;
  estimation::BatchSmoother b(o);
  ASSERT_TRUE(b.Solve(in, &sparse)) << sparse.message;
  for (const estimation::BatchSmoother::Summary* s : {&schur, &sparse}) {
    ASSERT_TRUE(s->calibration.covariance_ok) << s->calibration.covariance_message;
    EXPECT_GE(s->calibration.ft_bias_knots_N_m.size(), 50u);
    EXPECT_EQ(s->calibration.covariance_columns, 2);
  }
  EXPECT_EQ(schur.calibration.covariance_method, "schur");
  EXPECT_EQ(sparse.calibration.covariance_method, "sparse_ldlt");
  for (const char* name : {"ft_bias_residual_start_N_m", "ft_bias_residual_end_N_m",
                           "ft_bias_residual_drift_N_m_s"}) {
    SCOPED_TRACE(name);
    const estimation::CalibrationEstimate* x = schur.calibration.Find(name);
    const estimation::CalibrationEstimate* y = sparse.calibration.Find(name);
    ASSERT_TRUE(x != nullptr && y != nullptr);
    EXPECT_GT(y->model_std, 0.0);
    EXPECT_NEAR(x->model_std / y->model_std, 1.0, 1e-6);
    EXPECT_NEAR(x->std / y->std, 1.0, 1e-6);
  }
}

}  // namespace
}  // namespace feeler::pipeline
