// Self-calibration in the batch smoother (feeler/estimation/calibration.h):
// the switches, the calibrated residuals against the plain ones, and, on
// simulated logs with one effect of SYSTEM.md §10 injected at a time, the
// recovered value, its σ, its observability and the contact error after the
// re-localisation with it.
#include "feeler/estimation/calibration.h"

#include <gtest/gtest.h>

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
#include "feeler/evaluation/reconstruction_evaluation.h"
#include "feeler/io/log_directory.h"
#include "feeler/model/rod.h"
#include "feeler/pipeline/decode_log.h"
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
  EXPECT_EQ(o.time_offset_std_s, 0.005);
  EXPECT_EQ(o.stiffness_scale_prior, 1.2);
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

// 25 s of calib_wall (two passes of the weave would take 40 s; 25 s holds
// about 900 contact frames), for a seed.
std::vector<std::string> Base(int seed) {
  return {"duration_s=25", "seed=" + std::to_string(seed)};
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

// Simulates calib_wall with `effect` and without; reconstructs the clean log
// without calibration, the other without and with the calibration
// `states`, and checks each expected estimate.
Recovery ExpectRecovered(const char* states, const std::vector<std::string>& effect,
                         const std::vector<Expected>& expected, int seed) {
  Recovery r;
  SCOPED_TRACE(std::string(states) + " seed " + std::to_string(seed));
  const testing::ScenarioRun& clean = Simulated(Base(seed));
  std::vector<std::string> overrides = Base(seed);
  overrides.insert(overrides.end(), effect.begin(), effect.end());
  const testing::ScenarioRun& run = Simulated(overrides);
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

// 8 ms: seed 1 8.2 ± 1.5 ms, seed 2 10.3 ± 1.3 ms (1.7σ); the contact error
// returns to within 10 % of the clean log's (1.052 mm on seed 2, 1.409
// uncalibrated). Asserted: within 3σ, and σ ≤ 1.5 ms, what this 25 s log's
// wall-normal motion resolves; the 1 ms needs σ ≈ 0.3 ms (more
// motion towards the wall), so it is not asserted.
TEST(BatchCalibration, RecoversTheTimeOffset) {
  for (int seed : {1, 2}) {
    const Recovery r = ExpectRecovered(
        "time_offset",
        {"effects.time_offset.enabled=true", "effects.time_offset.value=0.008"},
        {{"time_offset_s", 0.008, 0.0045, true}}, seed);
    const estimation::CalibrationEstimate* e =
        r.calibrated.summary.estimator.calibration.Find("time_offset_s");
    if (e != nullptr) EXPECT_LE(e->std, 1.5e-3);
    EXPECT_LT(r.calibrated.contact_rms_m, 1.1 * r.clean.contact_rms_m);
  }
}

// 1.1: one pass on the contacts localised with the configured stiffness gave
// 1.089 ± 0.002 (seeds 1–8: 1.093, spread 0.004, every seed short) and a
// contact error of 1.6 mm; with the contacts localised again at the first
// pass's estimate the second pass gives 1.1025 ± 0.0021, 1.1016 ± 0.0018
// (seeds 1, 2; within 3σ) and a contact error of 0.95 and 0.98 mm, below the
// clean log's 1.08 and 1.09 mm (the clean log's own best stiffness is 1.005
// ± 0.002: the contact model's error, which the calibrated log shares).
// With the tap boundaries of the (Mz, My) detection the whole bias moved
// by +0.4 %: 1.1087 ± 0.0019, 1.1088 ± 0.0019 for 1.1, the clean logs
// 1.0094, 1.0085 (the contact model's own stiffness error, in neither σ).
// Asserted: the 2 %, the ratio to the clean log's own estimate
// within 3σ of the two (the injected change is recovered), and the contact
// error within 10 % of clean.
TEST(BatchCalibration, RecoversTheStiffnessScale) {
  for (int seed : {1, 2}) {
    const Recovery r = ExpectRecovered(
        "stiffness_scale",
        {"effects.stiffness_scale.enabled=true", "effects.stiffness_scale.value=1.1"},
        {{"stiffness_scale", 1.1, 0.022, false}}, seed);
    EXPECT_LT(r.calibrated.contact_rms_m, 1.1 * r.clean.contact_rms_m);
    const Outcome clean =
        ReconstructCalibrated(Simulated(Base(seed)).dir, "stiffness_scale");
    const estimation::CalibrationEstimate* e =
        r.calibrated.summary.estimator.calibration.Find("stiffness_scale");
    const estimation::CalibrationEstimate* c =
        clean.summary.estimator.calibration.Find("stiffness_scale");
    ASSERT_TRUE(e != nullptr && c != nullptr);
    EXPECT_LT(std::abs(e->value / c->value - 1.1), 3 * std::hypot(e->std, 1.1 * c->std));
  }
}

// p_BM (0.05, 0.02, 0.03) m from the motion capture and the IMU (the heading
// turns by ±0.17 rad): (50.1, 23.2, 30.16) ± (2.6, 2.6, 0.17) mm on seed 1.
// The contact error falls from 62 to 3.2 mm (seeds 2, 3: 4.2, 2.4 mm), not to
// within 10 % of the clean 1.08 mm: a lever-arm error δ moves every pose
// and so every contact by R δ, and x, y are seen only through the heading's
// turns (z through the depth sensor: 0.17 mm); the 10 % asks for δ ≲ 0.5 mm,
// five times the σ this log's ±0.17 rad gives. Asserted below a tenth of the
// uncalibrated.
TEST(BatchCalibration, RecoversTheLeverArm) {
  for (int seed : {1, 2}) {
    const Recovery r = ExpectRecovered("mocap_lever_arm",
                                       {"effects.mocap_lever_arm.enabled=true",
                                        "effects.lever_arm_m=[0.05, 0.02, 0.03]"},
                                       {{"lever_arm_x_m", 0.05, 0.005, true},
                                        {"lever_arm_y_m", 0.02, 0.005, true},
                                        {"lever_arm_z_m", 0.03, 0.005, true}},
                                       seed);
    EXPECT_LT(r.calibrated.contact_rms_m, 0.1 * r.uncalibrated.contact_rms_m);
  }
}

// 3 ticks (4.602 mrad, the simulator's offsets are whole ticks; the nearest
// to 5 mrad). On one plane over a narrow sweep the encoder zero turns the chord: nearly a
// translation of every tip along the normal, which the patches' offsets take
// (σ 2.8 mrad against the prior's 5). It is reported as not observable and
// the re-localisation keeps the configured zero (contact error as without
// calibration, to 1 %).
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
              0.01 * uncalibrated.contact_rms_m);
}

// Without an effect every observed estimate but the stiffness is consistent
// with its nominal value (3σ): seed 1 time −0.9 ± 1.2 ms, lever arm (0.4,
// 3.2, 0.16) ± (2.6, 2.6, 0.17) mm; the stiffness 1.0094 ± 0.0021 and
// 1.0085 ± 0.0020 (seeds 1, 2: the contact model's own error).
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
      // The stiffness carries the contact model's own error (1.0094 and
      // 1.0085 on seeds 1, 2 against σ 0.002): bounded at 1.5 %, not 3σ.
      if (e.name == "stiffness_scale")
        EXPECT_LT(std::abs(e.value - e.prior), 0.015) << e.name;
      else
        EXPECT_LT(std::abs(e.value - e.prior), 3 * e.std) << e.name;
    }
    // Stiffness, time offset and the three lever-arm axes.
    EXPECT_GE(observed, 5);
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
                           "ft_bias_drift_N_m_s"}) {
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
