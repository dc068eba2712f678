// `reconstruct` with the poses of the batch smoother against the smoothed
// motion capture, on simulated logs with their ground truth (fixed seeds: the
// scenarios' own).
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../common/scenario_run.h"
#include "common/temp_dir.h"
#include "feeler/estimation/wall_patches.h"
#include "feeler/evaluation/reconstruction_evaluation.h"
#include "feeler/io/log_directory.h"
#include "feeler/pipeline/decode_log.h"
#include "feeler/pipeline/reconstruct.h"

namespace feeler::pipeline {
namespace {
namespace fs = std::filesystem;

struct Outcome {
  ReconstructSummary summary;
  nlohmann::json json;
};

// Reconstructs `log` with `mode` (batch: wall patches of `patch_radius_m`, 0
// for none) and its ground truth into a scratch directory.
Outcome ReconstructWith(const std::string& log, PoseMode mode,
                        double patch_radius_m = 0.1) {
  Outcome r;
  testing::TempDir out("recon_poses");
  ReconstructOptions o;
  o.log_dir = log;
  o.output_dir = out.str();
  o.write_report = false;
  o.poses = mode;
  o.patch_radius_m = patch_radius_m;
  io::LogInfo info;
  std::string error;
  EXPECT_TRUE(io::ReadLogInfo(log, &info, &error)) << error;
  EXPECT_TRUE(ResolveConfig(info, "", {}, &o.config, &error)) << error;
  auto evaluator =
      evaluation::ReconstructionEvaluator::ForLog(log, o.config.tip.radius_m, &error);
  EXPECT_TRUE(evaluator) << error;
  o.evaluator = evaluator.get();
  EXPECT_TRUE(Reconstruct(o, &r.summary)) << r.summary.error;
  std::ifstream f(out.str() + "/summary.json");
  r.json = nlohmann::json::parse(f, nullptr, false);
  std::printf(
      "%s %s (patches %.2f m: %zu): trajectory RMS %.3f mm, contact RMS %.3f mm, map RMS "
      "%.3f mm, "
      "precision %.4f, recall %.4f, pose NEES %.2f (%.1f %% in bounds), "
      "without pose %lld, %.0fx real time\n",
      fs::path(log).filename().c_str(), ToString(mode), patch_radius_m,
      r.summary.estimator.patches.size(), r.summary.accuracy.trajectory_error_rms_m * 1e3,
      r.summary.accuracy.contacts.error.rms * 1e3, r.summary.accuracy.map.rms_m * 1e3,
      r.summary.accuracy.contacts.precision, r.summary.accuracy.contacts.recall,
      r.summary.accuracy.pose_nees_mean, r.summary.accuracy.pose_nees_in_95_bounds * 100,
      static_cast<long long>(r.summary.localise.counts.pose_unusable),
      r.summary.log_seconds / r.summary.processing_seconds);
  return r;
}

using testing::Simulated;

void ExpectBatchBeatsMocap(const std::string& scenario) {
  const testing::ScenarioRun& run = Simulated(scenario);
  ASSERT_TRUE(run.ok) << run.error;
  const Outcome mocap = ReconstructWith(run.dir, PoseMode::kMocap);
  const Outcome batch = ReconstructWith(run.dir, PoseMode::kBatch);
  ASSERT_EQ(batch.summary.estimator.used, PoseMode::kBatch)
      << batch.summary.estimator.warning;
  EXPECT_TRUE(batch.summary.estimator.converged);
  EXPECT_TRUE(batch.summary.estimator.covariance_ok);
  const evaluation::ReconstructionAccuracy& m = mocap.summary.accuracy;
  const evaluation::ReconstructionAccuracy& b = batch.summary.accuracy;
  // The smoother fuses the IMU (100 Hz, with its bias estimated) and depth
  // with the 100 Hz motion capture, where the quadratic mocap fit averages
  // ±0.15 s of 1 mm noise. Measured: 0.214 against 0.485 mm on pool_wall,
  // 0.226 against 0.478 mm on corner (ratio 0.44–0.47); bound 0.6, a margin
  // that still fails if the smoother's poses were not used (ratio 1).
  EXPECT_LT(b.trajectory_error_rms_m, 0.6 * m.trajectory_error_rms_m);
  // The contacts take the pose at the frame's instant: measured 1.009
  // against 1.224 mm (pool_wall), 0.937 against 1.127 mm (corner), ratio
  // 0.82–0.83; bound 0.92, since the rod's model and the moment noise, the
  // same in both runs, dominate the rest of the error.
  EXPECT_LT(b.contacts.error.rms, 0.92 * m.contacts.error.rms);
  // The same frames get poses (the smoother spans the motion capture).
  EXPECT_LE(batch.summary.localise.counts.pose_unusable,
            mocap.summary.localise.counts.pose_unusable);
  // Detection does not use the pose: identical to a handful of frames.
  EXPECT_NEAR(b.contacts.precision, m.contacts.precision, 0.01);
  EXPECT_NEAR(b.contacts.recall, m.contacts.recall, 0.01);
  // The estimator block.
  ASSERT_TRUE(batch.json.is_object());
  const nlohmann::json& e = batch.json["estimator"];
  EXPECT_EQ(e["mode"], "batch");
  EXPECT_TRUE(e["warning"].is_null());
  EXPECT_EQ(e["keyframes"].get<int>(), batch.summary.estimator.keyframes);
  EXPECT_GT(e["keyframes"].get<int>(), 0);
  EXPECT_GE(e["iterations"].get<int>(), 1);
  EXPECT_TRUE(e["final_cost"].is_number());
  EXPECT_TRUE(e["seconds"]["solve"].is_number());
  EXPECT_DOUBLE_EQ(e["trajectory_error_rms_m"].get<double>(), b.trajectory_error_rms_m);
  EXPECT_TRUE(e["pose_nees_mean"].is_number());
  EXPECT_EQ(mocap.json["estimator"]["mode"], "mocap");
}

TEST(ReconstructPoses, BatchBeatsMocapOnPoolWall) {
  ExpectBatchBeatsMocap("pool_wall");
  // The figures for pool_wall: trajectory ≤ 0.35 mm (measured 0.214)
  // and contacts ≤ 1.1 mm (measured 1.009).
  const Outcome batch = ReconstructWith(Simulated("pool_wall").dir, PoseMode::kBatch);
  EXPECT_LT(batch.summary.accuracy.trajectory_error_rms_m, 0.35e-3);
  EXPECT_LT(batch.summary.accuracy.contacts.error.rms, 1.1e-3);
}

TEST(ReconstructPoses, BatchWallPatchesFitThePoolWallAndTheContactsDoNotDegrade) {
  const testing::ScenarioRun& run = Simulated("pool_wall");
  ASSERT_TRUE(run.ok) << run.error;
  const Outcome mocap = ReconstructWith(run.dir, PoseMode::kMocap, 0.0);
  const Outcome poses_only = ReconstructWith(run.dir, PoseMode::kBatch, 0.0);
  const Outcome joint = ReconstructWith(run.dir, PoseMode::kBatch, 0.1);
  ASSERT_EQ(joint.summary.estimator.used, PoseMode::kBatch)
      << joint.summary.estimator.warning;
  EXPECT_TRUE(joint.summary.estimator.converged);
  EXPECT_TRUE(joint.summary.estimator.covariance_ok);
  EXPECT_EQ(poses_only.summary.estimator.contact_factors, 0);
  // Nearly every tip contact gets a factor (shaft contacts and those outside
  // the keyframes' span do not).
  EXPECT_GT(joint.summary.estimator.contact_factors, 0.9 * joint.summary.contacts);
  // The wall is the plane x = 1 m, normal −x (d = −1): every patch with more
  // than 20 contacts lies on it within 1 mm at its centroid (the contacts'
  // 1 mm noise averaged over the patch), and within 0.05 rad in normal where
  // its contacts span it.
  const auto& patches = joint.summary.estimator.patches;
  ASSERT_FALSE(patches.empty());
  int checked = 0;
  for (const estimation::WallPatch& p : patches) {
    if (p.contacts <= 20) continue;
    ++checked;
    EXPECT_NEAR(p.centroid_W.x() + p.Distance(p.centroid_W) * -p.n_W.x(), 1.0, 1e-3);
    // The normal only where the contacts span the patch in two directions
    // (fit's tilt σ ≤ 0.03 rad): a patch touched along one sweep may turn
    // about that line (BatchSmoother::Options::Contact::hold_line_patch_normals).
    const Eigen::Matrix2d tilt = p.covariance.topLeftCorner<2, 2>();
    if (tilt.trace() > 2 * 0.03 * 0.03) continue;
    EXPECT_LT(std::acos(std::min(1.0, -p.n_W.x())), 0.05) << p.n_W.transpose();
  }
  EXPECT_GT(checked, 0);
  // The rule: the contacts do not degrade the contact RMS against
  // the motion capture (1.224 mm), nor against the batch without them
  // (1.009 mm) by more than 2 % (the pose fits the patches as well as the
  // motion capture; a tenth of a standard deviation of the RMS over ~5000
  // contacts).
  const double rms = joint.summary.accuracy.contacts.error.rms;
  EXPECT_LT(rms, mocap.summary.accuracy.contacts.error.rms);
  EXPECT_LT(rms, 1.02 * poses_only.summary.accuracy.contacts.error.rms);
  EXPECT_LT(joint.summary.accuracy.trajectory_error_rms_m,
            1.05 * poses_only.summary.accuracy.trajectory_error_rms_m);
  // summary.json lists the patches.
  ASSERT_TRUE(joint.json.is_object());
  const nlohmann::json& e = joint.json["estimator"];
  EXPECT_EQ(e["contact_factors"].get<int>(), joint.summary.estimator.contact_factors);
  ASSERT_TRUE(e["patches"].is_array());
  EXPECT_EQ(e["patches"].size(), patches.size());
  EXPECT_TRUE(e["patches"][0]["offset_std_m"].is_number());
  // A point-like patch's normal is held (hold_point_patch_normals): its
  // tilt σ is the floor's (estimation::TiltFloorCovariance, the larger
  // axis, at least TiltFloorStd), not the fit's N-fold smaller one; the
  // other patches keep the fit's. Both from the same patch's statistics:
  // equal to rounding (1e-12 rad).
  const double prior = estimation::WallPatchMap::Options().normal_prior_std_rad;
  int point_like = 0;
  for (size_t j = 0; j < patches.size(); ++j) {
    const estimation::WallPatch& p = patches[j];
    const double reported = e["patches"][j]["tilt_std_rad"].get<double>();
    const double larger = std::sqrt(
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(p.covariance.topLeftCorner<2, 2>())
            .eigenvalues()
            .maxCoeff());
    EXPECT_NEAR(reported, larger, 1e-12);
    if (!estimation::IsPointLike(p, prior)) continue;
    ++point_like;
    const double floor_larger = std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(
                                              estimation::TiltFloorCovariance(p, prior))
                                              .eigenvalues()
                                              .maxCoeff());
    EXPECT_NEAR(reported, floor_larger, 1e-12) << "patch " << j;
    EXPECT_GE(reported, estimation::TiltFloorStd(p, prior) - 1e-12) << "patch " << j;
  }
  EXPECT_GT(point_like, 0);
}

TEST(ReconstructPoses, BatchBeatsMocapOnCorner) { ExpectBatchBeatsMocap("corner"); }

TEST(ReconstructPoses, BatchBridgesATwoSecondMocapOcclusion) {
  const testing::ScenarioRun& run =
      Simulated("pool_wall", {"sensors.mocap_dropouts=[[30.0, 32.0]]"});
  ASSERT_TRUE(run.ok) << run.error;
  const testing::ScenarioRun& clear = Simulated("pool_wall");
  ASSERT_TRUE(clear.ok) << clear.error;
  const Outcome mocap = ReconstructWith(run.dir, PoseMode::kMocap);
  const Outcome batch = ReconstructWith(run.dir, PoseMode::kBatch);
  const Outcome batch_clear = ReconstructWith(clear.dir, PoseMode::kBatch);
  ASSERT_EQ(batch.summary.estimator.used, PoseMode::kBatch);
  // The occlusion is real: the motion capture leaves the 2 s of frames
  // (77 Hz: 154 measured) without a pose ...
  EXPECT_GE(mocap.summary.localise.counts.pose_gap, 140);
  // ... and the smoother, bridging it by the IMU and depth, none.
  EXPECT_EQ(batch.summary.localise.counts.pose_unusable, 0);
  // Contacts in the gap are placed by a pose propagated over 2 s: the
  // issue's bound, 1.3× the unoccluded run's RMS (measured 1.014 against
  // 1.009 mm).
  EXPECT_LT(batch.summary.accuracy.contacts.error.rms,
            1.3 * batch_clear.summary.accuracy.contacts.error.rms);
  EXPECT_GE(batch.summary.contacts, mocap.summary.contacts);
}

TEST(ReconstructPoses, BatchWithoutImuFallsBackToMocapWithAWarning) {
  const testing::ScenarioRun& run = Simulated("pool_wall", {"duration_s=8"});
  ASSERT_TRUE(run.ok) << run.error;
  testing::TempDir copy("no_imu");
  fs::copy(run.dir, copy.str(), fs::copy_options::recursive);
  ASSERT_TRUE(fs::remove(copy.str() + "/imu.csv"));
  const Outcome batch = ReconstructWith(copy.str(), PoseMode::kBatch);
  const Outcome mocap = ReconstructWith(copy.str(), PoseMode::kMocap);
  EXPECT_EQ(batch.summary.estimator.used, PoseMode::kMocap);
  EXPECT_NE(batch.summary.estimator.warning.find("IMU"), std::string::npos)
      << batch.summary.estimator.warning;
  ASSERT_TRUE(batch.json.is_object());
  EXPECT_EQ(batch.json["estimator"]["mode"], "mocap");
  EXPECT_EQ(batch.json["estimator"]["requested"], "batch");
  EXPECT_TRUE(batch.json["estimator"]["warning"].is_string());
  // The fallback is the mocap reconstruction itself.
  EXPECT_EQ(batch.summary.contacts, mocap.summary.contacts);
  EXPECT_DOUBLE_EQ(batch.summary.accuracy.trajectory_error_rms_m,
                   mocap.summary.accuracy.trajectory_error_rms_m);
}

TEST(ReconstructPoses, ParsePoseModeTakesTheThreeModesAndRejectsUnknownNames) {
  PoseMode mode = PoseMode::kMocap;
  std::string error;
  EXPECT_TRUE(ParsePoseMode("batch", &mode, &error));
  EXPECT_EQ(mode, PoseMode::kBatch);
  EXPECT_TRUE(ParsePoseMode("mocap", &mode, &error));
  EXPECT_EQ(mode, PoseMode::kMocap);
  EXPECT_TRUE(ParsePoseMode("window", &mode, &error));
  EXPECT_EQ(mode, PoseMode::kWindow);
  EXPECT_FALSE(ParsePoseMode("gps", &mode, &error));
  EXPECT_NE(error.find("mocap, batch or window"), std::string::npos) << error;
}

// The window streamed over the log (the frames localised alongside, each once
// the keyframes around it have left the window) against the smoothed motion
// capture, on pool_wall.
TEST(ReconstructPoses, StreamedWindowBeatsMocapOnPoolWall) {
  const testing::ScenarioRun& run = Simulated("pool_wall");
  ASSERT_TRUE(run.ok) << run.error;
  const Outcome mocap = ReconstructWith(run.dir, PoseMode::kMocap);
  const Outcome window = ReconstructWith(run.dir, PoseMode::kWindow);
  ASSERT_EQ(window.summary.estimator.used, PoseMode::kWindow)
      << window.summary.estimator.warning;
  const evaluation::ReconstructionAccuracy& m = mocap.summary.accuracy;
  const evaluation::ReconstructionAccuracy& w = window.summary.accuracy;
  // Measured 0.219 against 0.485 mm (seed 1), as the whole-log replay
  // before it; bound 0.6 of the motion capture's, as the batch's test.
  EXPECT_LT(w.trajectory_error_rms_m, 0.6 * m.trajectory_error_rms_m);
  // Contacts 0.973 against 1.224 mm; bound 0.92 as the batch's.
  EXPECT_LT(w.contacts.error.rms, 0.92 * m.contacts.error.rms);
  // The smoothed covariances of the keyframes that left the window: 94.9 %
  // of the frames in the 95 % bounds (a newest-keyframe covariance gave 71 %).
  EXPECT_GT(w.pose_nees_in_95_bounds, 0.9);
  // Every frame that the motion capture places gets a window pose but the
  // first (before the first keyframe, at the first motion-capture sample's
  // instant), as in the whole-log replay.
  EXPECT_LE(window.summary.localise.counts.pose_unusable,
            mocap.summary.localise.counts.pose_unusable + 1);
  ASSERT_TRUE(window.json.is_object());
  const nlohmann::json& e = window.json["estimator"];
  EXPECT_EQ(e["mode"], "window");
  EXPECT_TRUE(e["warning"].is_null());
  // 10 Hz keyframes over the 70 s log, a Solve at each.
  EXPECT_GT(e["keyframes"].get<int>(), 600);
  EXPECT_EQ(e["solves"].get<int>(), window.summary.estimator.window_solves);
  EXPECT_GT(e["solves"].get<int>(), 600);
  EXPECT_GT(window.summary.estimator.contact_factors, 100);
  EXPECT_FALSE(window.summary.estimator.patches.empty());
}

TEST(ReconstructPoses, WindowWithoutImuFallsBackToMocapWithAWarning) {
  const testing::ScenarioRun& run = Simulated("pool_wall", {"duration_s=8"});
  ASSERT_TRUE(run.ok) << run.error;
  testing::TempDir copy("no_imu_window");
  fs::copy(run.dir, copy.str(), fs::copy_options::recursive);
  ASSERT_TRUE(fs::remove(copy.str() + "/imu.csv"));
  const Outcome window = ReconstructWith(copy.str(), PoseMode::kWindow);
  const Outcome mocap = ReconstructWith(copy.str(), PoseMode::kMocap);
  EXPECT_EQ(window.summary.estimator.used, PoseMode::kMocap);
  EXPECT_NE(window.summary.estimator.warning.find("IMU"), std::string::npos)
      << window.summary.estimator.warning;
  EXPECT_EQ(window.summary.contacts, mocap.summary.contacts);
  EXPECT_DOUBLE_EQ(window.summary.accuracy.trajectory_error_rms_m,
                   mocap.summary.accuracy.trajectory_error_rms_m);
}

}  // namespace
}  // namespace feeler::pipeline
