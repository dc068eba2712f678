// Contact detection and localisation: the pose buffer, the localiser's
// geometry and covariance, and the whole chain on simulated logs against
// their truth.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "feeler/config/yaml_config.h"
#include "feeler/contact/contact_estimator.h"
#include "feeler/contact/pose_buffer.h"
#include "feeler/evaluation/contact_evaluation.h"
#include "feeler/pipeline/localise_log.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace feeler::contact {
namespace {

using evaluation::ContactEvaluation;
using evaluation::ContactEvaluator;
using evaluation::ReadTruthAntenna;
using evaluation::TruthAntennaRow;

namespace fs = std::filesystem;

std::string ScenarioPath(const std::string& name) {
  return std::string(FEELER_SOURCE_DIR) + "/data/scenarios/" + name + ".yaml";
}

TEST(PoseBuffer, InterpolatesAConstantVelocityMotionExactly) {
  PoseBuffer::Options o;
  o.latency_s = 0.0;
  o.half_window_s = 0.0;
  PoseBuffer buf(o);
  for (int i = 0; i < 20; ++i) {
    const double t = 0.01 * i;
    buf.Push(static_cast<int64_t>(t * 1e9), Eigen::Vector3d(0.1 * t, -0.2 * t, 0.5),
             Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * t, Eigen::Vector3d::UnitZ())));
  }
  PoseEstimate p;
  ASSERT_EQ(buf.Query(static_cast<int64_t>(0.0537e9), &p), PoseBuffer::Status::kOk);
  // Linear position and constant-rate yaw are reproduced to rounding.
  EXPECT_NEAR((p.p_WB - Eigen::Vector3d(0.1 * 0.0537, -0.2 * 0.0537, 0.5)).norm(), 0,
              1e-12);
  EXPECT_NEAR(p.yaw(), 0.3 * 0.0537, 1e-9);
  EXPECT_NEAR((p.v_WB - Eigen::Vector3d(0.1, -0.2, 0)).norm(), 0, 1e-9);
  EXPECT_NEAR(p.w_WB.z(), 0.3, 1e-9);
}

TEST(PoseBuffer, RefusesLongGapsAndAppliesLatencyAndLeverArm) {
  PoseBuffer::Options o;
  o.latency_s = 0.005;
  o.max_gap_s = 0.05;
  o.p_BM = Eigen::Vector3d(0.1, 0, 0);
  o.half_window_s = 0.0;
  PoseBuffer buf(o);
  const Eigen::Quaterniond yaw90(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  for (int i = 0; i < 10; ++i)
    buf.Push(static_cast<int64_t>(i * 1e7), Eigen::Vector3d::Zero(), yaw90);
  for (int i = 20; i < 30; ++i)
    buf.Push(static_cast<int64_t>(i * 1e7), Eigen::Vector3d::Zero(), yaw90);
  PoseEstimate p;
  // 0.1 s gap between 0.085 s and 0.185 s (true times): refused inside it.
  EXPECT_EQ(buf.Query(static_cast<int64_t>(0.13e9), &p), PoseBuffer::Status::kGap);
  ASSERT_EQ(buf.Query(static_cast<int64_t>(0.05e9), &p), PoseBuffer::Status::kOk);
  // Body origin = marker position − R_WM p_BM = (0, −0.1, 0) at 90° yaw.
  EXPECT_NEAR((p.p_WB - Eigen::Vector3d(0, -0.1, 0)).norm(), 0, 1e-12);
  EXPECT_EQ(buf.Query(static_cast<int64_t>(0.3e9), &p), PoseBuffer::Status::kNotYet);
}

TEST(PoseBuffer, SmootherReducesWhiteNoiseAsItsCovarianceSays) {
  PoseBuffer::Options o;
  o.latency_s = 0.0;
  o.half_window_s = 0.15;
  o.noise_std_m = 0.001;
  o.capacity = 2000;
  PoseBuffer buf(o);
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0.0, 0.001);
  for (int i = 0; i < 1000; ++i) {
    const double t = 0.01 * i;
    buf.Push(static_cast<int64_t>(std::llround(t * 1e9)),
             Eigen::Vector3d(0.05 * t + n(rng), 0.02 * t * t + n(rng), n(rng)),
             Eigen::Quaterniond::Identity());
  }
  double ss = 0, predicted = 0;
  int count = 0;
  for (int i = 50; i < 950; i += 3) {
    const double t = 0.01 * i + 0.004;
    PoseEstimate p;
    ASSERT_EQ(buf.Query(static_cast<int64_t>(std::llround(t * 1e9)), &p),
              PoseBuffer::Status::kOk);
    const Eigen::Vector3d truth(0.05 * t, 0.02 * t * t, 0);
    ss += (p.p_WB - truth).squaredNorm() / 3.0;
    predicted += p.cov_p(0, 0);
    ++count;
  }
  const double rms = std::sqrt(ss / count), predicted_std = std::sqrt(predicted / count);
  // 31 samples, quadratic fit: the centre's std is about 0.27 of the raw
  // noise. 300 queries over 3 axes (correlated through the window) estimate
  // it to about ±15 %.
  EXPECT_LT(rms, 0.4e-3);
  EXPECT_NEAR(rms / predicted_std, 1.0, 0.2);
}

TEST(ContactLocaliser, CovarianceMatchesFiniteDifferencesOfTheAngle) {
  config::SystemConfig c;
  c.sensors.ft.noise_std.setZero();
  c.contact.stiffness_rel_std = 0.0;
  c.contact.time_offset_std_s = 0.0;
  ContactLocaliser loc(c);
  PoseEstimate pose;
  pose.p_WB = Eigen::Vector3d(0.5, -1, -0.6);
  pose.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(1.2, Eigen::Vector3d::UnitZ()));
  const Eigen::Vector2d n_A(0.3, 0.95);
  const double theta = -0.9, psi = 0.05;
  const ContactPoint p =
      loc.Localise(theta, psi, n_A.normalized(), 0.0, pose, loc.length());
  // Only the encoder contributes: cov = σθ² J Jᵀ with J = ∂p/∂θ.
  const double h = 1e-6;
  const Eigen::Vector3d J =
      (loc.Localise(theta + h, psi, n_A.normalized(), 0.0, pose, loc.length()).p_WC -
       loc.Localise(theta - h, psi, n_A.normalized(), 0.0, pose, loc.length()).p_WC) /
      (2 * h);
  const double tick = 2 * M_PI / 4096;
  const Eigen::Matrix3d expected = tick * tick / 12.0 * J * J.transpose();
  EXPECT_LT((p.cov_W - expected).norm(), 1e-3 * expected.norm());
  // The contact point lies the sphere radius from the tip centre, along −n.
  EXPECT_NEAR((p.p_WT - p.p_WC).norm(), c.tip.radius_m, 1e-12);
  EXPECT_GT((p.p_WT - p.p_WC).dot(p.normal_W), 0.0);
}

struct Localised {
  ContactEvaluation eval;
  pipeline::LocaliseLogSummary summary;
};

// `ov`: scenario overrides; `estimator_ov`: overrides of the estimator's
// config (the shipped default otherwise).
Localised SimulateAndLocalise(const std::string& scenario,
                              const std::vector<std::string>& ov,
                              const std::vector<std::string>& estimator_ov = {}) {
  sim::Scenario sc;
  config::SystemConfig sys;
  std::string error;
  EXPECT_TRUE(sim::LoadScenario(ScenarioPath(scenario), ov, &sc, &sys, &error)) << error;
  const std::string dir = (fs::temp_directory_path() /
                           ("feeler_contact_" + scenario + std::to_string(::getpid())))
                              .string();
  fs::remove_all(dir);
  sim::SimulationOptions so;
  so.output_dir = dir;
  so.scenario_dir = sim::ScenarioDirectory(ScenarioPath(scenario));
  sim::SimulationSummary ss;
  EXPECT_TRUE(sim::Simulate(sc, sys, so, &ss)) << ss.error;
  // The estimator's config: the shipped default (what a user runs with).
  config::SystemConfig est;
  EXPECT_TRUE(config::LoadSystemConfig(config::DefaultConfigPath(), &est, &error))
      << error;
  est.medium = sys.medium;
  EXPECT_TRUE(config::ApplyOverrides(estimator_ov, &est, &error)) << error;
  std::unordered_map<int64_t, TruthAntennaRow> truth;
  EXPECT_TRUE(ReadTruthAntenna(dir + "/truth/antenna.csv", &truth, &error)) << error;
  ContactEvaluator evaluator(truth, est.tip.radius_m);
  pipeline::LocaliseLogOptions lo;
  lo.log_dir = dir;
  lo.config = est;
  lo.on_frame = [&](const FrameResult& f) { evaluator.Add(f); };
  Localised out;
  EXPECT_TRUE(pipeline::LocaliseLog(lo, &out.summary)) << out.summary.error;
  out.eval = evaluator.Result();
  fs::remove_all(dir);
  return out;
}

TEST(LocaliseLog, PoolWallDetectionAndAccuracyAgainstTruth) {
  const Localised r = SimulateAndLocalise("pool_wall", {"duration_s=30", "seed=3"});
  const ContactEvaluation& e = r.eval;
  ASSERT_GT(e.true_positive, 200);
  // Measured over 5 seeds of the full 70 s run: precision ≈ 0.97, recall ≈
  // 0.96 (the frames at onset and release carry less force than the noise),
  // RMS ≈ 1.2 mm. On one 30 s seed the bounds leave room for its scatter.
  EXPECT_GE(e.precision, 0.94);
  EXPECT_GE(e.recall, 0.93);
  EXPECT_LE(e.error.rms, 2.0e-3);
  EXPECT_LE(e.error.max, 6.0e-3);
  // Consistent covariance: the NEES of ≥ 90 % of contacts in the 95 % bounds,
  // and its mean near 3 (±1: contacts of a tap share the pose error).
  EXPECT_GE(e.nees_in_bounds, 0.9);
  EXPECT_NEAR(e.nees_mean, 3.0, 1.0);
  EXPECT_EQ(r.summary.counts.pose_unusable, 0);
}

TEST(LocaliseLog, MotionCaptureDropoutsAreCountedNotBridged) {
  const Localised r = SimulateAndLocalise(
      "pool_wall",
      {"duration_s=20", "seed=4", "sensors.mocap_dropouts=[[5.0, 5.5], [12.0, 12.2]]"});
  // 0.7 s of occlusion at ≈ 77 Hz: about 54 frames without a pose.
  EXPECT_NEAR(static_cast<double>(r.summary.counts.pose_gap), 0.7 * 77, 10);
  EXPECT_LE(r.eval.error.rms, 2.0e-3);
}

TEST(LocaliseLog, MissingMotionCaptureIsAClearError) {
  const std::string dir =
      (fs::temp_directory_path() / ("feeler_nomocap" + std::to_string(::getpid())))
          .string();
  fs::remove_all(dir);
  fs::create_directories(dir);
  fs::copy_file(std::string(FEELER_SOURCE_DIR) + "/data/logs/sample/haptic.csv",
                dir + "/haptic.csv");
  pipeline::LocaliseLogOptions lo;
  lo.log_dir = dir;
  pipeline::LocaliseLogSummary s;
  EXPECT_FALSE(pipeline::LocaliseLog(lo, &s));
  EXPECT_NE(s.error.find("mocap.csv"), std::string::npos) << s.error;
  fs::remove_all(dir);
}

}  // namespace
}  // namespace feeler::contact

namespace feeler::contact {
namespace {

using evaluation::ContactEvaluation;
using evaluation::ContactEvaluator;
using evaluation::ReadTruthAntenna;
using evaluation::TruthAntennaRow;

TEST(LocaliseLog, TapsAtTheSweepTurnaroundOnARoughWall) {
  // mesh_wall: the rough quay wall sits at the edge of the sweep, so most taps
  // begin while the base decelerates and end as it turns back, where the free
  // rod's predicted moment swings with the reversal. Its facets tilt up to
  // ~35° out of the vertical: the rod bends out of the sweep plane as well
  // (include/feeler/sim/rod_contact.h), so at the same push the in-plane
  // moment Mz is smaller; detection tests (Mz, My) together (recall 0.951
  // with the planar contact model, 0.815 on Mz alone with the tilt). The
  // localiser takes the tilt from My (with the prior
  // contact.wall_tilt_std_rad = 0.3 on top). Measured on this seed:
  // precision 0.945, recall 0.815, RMS 1.28 mm, NEES in the 95 % bounds
  // 91.8 %. The bounds sit ~2.5 % below; the run is deterministic.
  const Localised r =
      SimulateAndLocalise("mesh_wall", {"seed=6"}, {"contact.wall_tilt_std_rad=0.3"});
  const ContactEvaluation& e = r.eval;
  SCOPED_TRACE(e.BriefReport());
  ASSERT_GT(e.true_positive, 150);
  EXPECT_GE(e.precision, 0.92);
  EXPECT_GE(e.recall, 0.79);
  EXPECT_LE(e.error.rms, 1.6e-3);
  EXPECT_GE(e.nees_in_bounds, 0.89);
}

TEST(LocaliseLog, TheTiltOfARoughWallIsSeenInMzAndMy) {
  // mesh_wall's facets tilt up to ~35° out of the vertical: the tip slides up
  // or down along them by Lχ (χ = ψ n_z / n_y, up to ≈ 15 mm), and the sensor
  // reads My / Mz = −n_z / n_y. Localised with the tilt from −My against Γ
  // (no tilt prior), over seeds 1–3. Measured: z RMS 0.66 / 0.56 / 0.58 mm,
  // NEES in the 95 % bounds 91.7 / 97.1 / 96.3 % (planar contact model, a
  // planar wall in the simulator: z 0.95 / 0.93 / 0.72 mm, NEES 81–85 %).
  for (int seed = 1; seed <= 3; ++seed) {
    const Localised r =
        SimulateAndLocalise("mesh_wall", {"seed=" + std::to_string(seed)});
    const ContactEvaluation& e = r.eval;
    SCOPED_TRACE(e.BriefReport());
    ASSERT_GT(e.true_positive, 150) << "seed " << seed;
    // The targets: z RMS ≤ 1.2 mm, NEES in the 95 % bounds ≥ 90 %.
    EXPECT_LE(e.error_z_rms, 1.2e-3) << "seed " << seed;
    EXPECT_GE(e.nees_in_bounds, 0.9) << "seed " << seed;
  }
}

TEST(LocaliseLog, ShaftContactsAreFlaggedAndPlacedAlongTheRod) {
  const Localised r = SimulateAndLocalise("shaft_edge", {"seed=6"});
  const ContactEvaluation& e = r.eval;
  ASSERT_GT(e.shaft_true, 200);
  // Measured: every shaft frame flagged, error RMS 2.9 mm, max 8.7 mm; the
  // issue's bound is 10 mm. The contact distance comes from Γ = F⊥·a over
  // each tap (force noise 5 mN on F⊥ ≈ 50–300 mN).
  EXPECT_GE(static_cast<double>(e.shaft_flagged) / e.shaft_true, 0.95);
  EXPECT_LE(e.shaft_error.rms, 6e-3);
  EXPECT_LE(e.shaft_error.max, 10e-3);
  EXPECT_GE(e.precision, 0.95);
  EXPECT_GE(e.recall, 0.95);
}

TEST(LocaliseLog, ATurnaroundTapOfAFewFramesIsNotTakenForAShaftContact) {
  // mesh_wall seed 2: its first tap lies at the sweep's turnaround, four
  // loading frames over 11 mrad. Their scatter about the loading line was
  // 0.11 mN·m against 1 mN·m of moment noise (chance, with two degrees of
  // freedom), so the slope's standard error came out 0.019 N·m/rad and its
  // slope, 0.65 N·m/rad, passed the shaft test (steeper than the 0.61 of a
  // tip contact at 0.85 L by two standard errors): the tap was placed along
  // the rod, contact RMS 5.8 mm and map RMS 6.5 mm from the CLI. With the
  // moment noise as the floor of the line's scatter (error 0.12 N·m/rad):
  // no shaft tap. The other bounds are the seed-6 test's.
  const Localised r = SimulateAndLocalise("mesh_wall", {"seed=2"});
  EXPECT_EQ(r.summary.counts.shaft_taps, 0);
  EXPECT_LE(r.eval.error.rms, 2.5e-3);
  EXPECT_GE(r.eval.precision, 0.88);
}

}  // namespace
}  // namespace feeler::contact
