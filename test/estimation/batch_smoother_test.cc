#include "feeler/estimation/batch_smoother.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "../common/numeric_csv.h"
#include "feeler/common/so3.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace feeler::estimation {
namespace {
namespace fs = std::filesystem;

std::string Simulated(const std::string& name, const std::vector<std::string>& overrides,
                      config::SystemConfig* system) {
  const std::string path =
      std::string(FEELER_SOURCE_DIR) + "/data/scenarios/" + name + ".yaml";
  sim::Scenario scenario;
  std::string error;
  EXPECT_TRUE(sim::LoadScenario(path, overrides, &scenario, system, &error)) << error;
  static int run = 0;
  const std::string dir = (fs::temp_directory_path() /
                           ("feeler_est_" + name + "_" + std::to_string(::getpid()) +
                            "_" + std::to_string(run++)))
                              .string();
  fs::remove_all(dir);
  sim::SimulationOptions o;
  o.output_dir = dir;
  o.scenario_dir = sim::ScenarioDirectory(path);
  sim::SimulationSummary summary;
  EXPECT_TRUE(sim::Simulate(scenario, *system, o, &summary)) << summary.error;
  return dir;
}

struct TruthPose {
  int64_t stamp_ns;
  Eigen::Quaterniond q;
  Eigen::Vector3d p;
};

std::vector<TruthPose> ReadTruth(const std::string& dir) {
  std::vector<TruthPose> out;
  for (const auto& r : testing::ReadNumericCsv(dir + "/truth/pose.csv"))
    out.push_back({std::llround(r[0]),
                   Eigen::Quaterniond(r[7], r[4], r[5], r[6]).normalized(),
                   Eigen::Vector3d(r[1], r[2], r[3])});
  return out;
}

// Truth at t_ns, interpolated; false outside.
bool TruthAt(const std::vector<TruthPose>& truth, int64_t t_ns, Eigen::Quaterniond* q,
             Eigen::Vector3d* p) {
  auto it =
      std::lower_bound(truth.begin(), truth.end(), t_ns,
                       [](const TruthPose& a, int64_t t) { return a.stamp_ns < t; });
  if (it == truth.end()) return false;
  if (it->stamp_ns == t_ns) {
    *q = it->q;
    *p = it->p;
    return true;
  }
  if (it == truth.begin()) return false;
  const TruthPose& a = *(it - 1);
  const double s = double(t_ns - a.stamp_ns) / double(it->stamp_ns - a.stamp_ns);
  *q = a.q.slerp(s, it->q);
  *p = a.p + s * (it->p - a.p);
  return true;
}

double Yaw(const Eigen::Quaterniond& q) {
  const Eigen::Matrix3d R = q.toRotationMatrix();
  return std::atan2(R(1, 0), R(0, 0));
}

struct Errors {
  double position_rms_m = 0, yaw_rms_rad = 0;
  Eigen::Vector3d axis_rms_m = Eigen::Vector3d::Zero();
  int n = 0;
  void Add(const Eigen::Vector3d& dp, double dyaw) {
    position_rms_m += dp.squaredNorm();
    axis_rms_m += dp.cwiseAbs2();
    dyaw = std::remainder(dyaw, 2 * M_PI);
    yaw_rms_rad += dyaw * dyaw;
    ++n;
  }
  void Finish() {
    position_rms_m = std::sqrt(position_rms_m / n);
    axis_rms_m = (axis_rms_m / n).cwiseSqrt();
    yaw_rms_rad = std::sqrt(yaw_rms_rad / n);
  }
};

struct Evaluation {
  Errors smoother;                           // PoseAt at every truth stamp
  Errors mocap_raw;                          // body pose from mocap, at its stamp
  Errors mocap_delayed;                      // body pose from mocap, at stamp − latency
  Errors occluded;                           // smoother inside the dropout window
  double nees_mean = 0, nees_within_95 = 0;  // keyframes
  int keyframes = 0;
  BatchSmoother::Summary summary;
};

Evaluation Evaluate(const std::string& dir, const config::SystemConfig& system,
                    double occlusion_begin_s = -1, double occlusion_end_s = -1) {
  Evaluation ev;
  SmootherInput in;
  std::string error;
  EXPECT_TRUE(ReadSmootherInput(dir, &in, &error)) << error;
  BatchSmoother::Options options = BatchSmoother::Options::FromConfig(system);
  BatchSmoother smoother(options);
  EXPECT_TRUE(smoother.Solve(in, &ev.summary)) << ev.summary.message;
  std::printf("%s\n", ev.summary.BriefReport().c_str());
  const std::vector<TruthPose> truth = ReadTruth(dir);
  for (const TruthPose& t : truth) {
    Eigen::Isometry3d X;
    if (!smoother.PoseAt(t.stamp_ns, &X)) continue;
    const Eigen::Quaterniond q(X.linear());
    ev.smoother.Add(X.translation() - t.p, Yaw(q) - Yaw(t.q));
    const double t_s = (t.stamp_ns - sim::kLogEpochNs) * 1e-9;
    if (t_s >= occlusion_begin_s && t_s < occlusion_end_s)
      ev.occluded.Add(X.translation() - t.p, Yaw(q) - Yaw(t.q));
  }
  const int64_t latency_ns = std::llround(options.mocap_latency_s * 1e9);
  for (const MocapSample& m : in.mocap) {
    const Eigen::Vector3d p_WB = m.p_WM - m.q_WM * options.p_BM_m;
    Eigen::Quaterniond q;
    Eigen::Vector3d p;
    if (TruthAt(truth, m.stamp_ns, &q, &p))
      ev.mocap_raw.Add(p_WB - p, Yaw(m.q_WM) - Yaw(q));
    if (TruthAt(truth, m.stamp_ns - latency_ns, &q, &p))
      ev.mocap_delayed.Add(p_WB - p, Yaw(m.q_WM) - Yaw(q));
  }
  // NEES of the keyframe poses, perturbation (φ in W, δp) as documented:
  // χ²₆ 95 % quantile 12.592.
  int within = 0;
  for (const auto& k : smoother.keyframes()) {
    Eigen::Quaterniond q;
    Eigen::Vector3d p;
    if (!TruthAt(truth, k.state.stamp_ns, &q, &p)) continue;
    Eigen::Matrix<double, 6, 1> e;
    e << common::so3::LogMatrix<double>(
        (q * k.state.q_WB.conjugate()).toRotationMatrix()),
        p - k.state.p_WB;
    const double nees = e.dot(k.pose_covariance.ldlt().solve(e));
    ev.nees_mean += nees;
    if (nees <= 12.592) ++within;
    ++ev.keyframes;
  }
  ev.nees_mean /= std::max(1, ev.keyframes);
  ev.nees_within_95 = double(within) / std::max(1, ev.keyframes);
  for (Errors* e : {&ev.smoother, &ev.mocap_raw, &ev.mocap_delayed})
    if (e->n) e->Finish();
  if (ev.occluded.n) ev.occluded.Finish();
  std::printf(
      "position RMS: smoother %.3f mm, mocap raw %.3f mm, mocap at stamp-latency %.3f "
      "mm\n"
      "yaw RMS: smoother %.3f mrad, mocap raw %.3f mrad, mocap at stamp-latency %.3f "
      "mrad\n"
      "keyframe NEES: mean %.2f (dof 6), within chi2_6 95%%: %.1f %%\n",
      1e3 * ev.smoother.position_rms_m, 1e3 * ev.mocap_raw.position_rms_m,
      1e3 * ev.mocap_delayed.position_rms_m, 1e3 * ev.smoother.yaw_rms_rad,
      1e3 * ev.mocap_raw.yaw_rms_rad, 1e3 * ev.mocap_delayed.yaw_rms_rad, ev.nees_mean,
      100 * ev.nees_within_95);
  std::printf("smoother position RMS per axis (x, y, z): %.3f %.3f %.3f mm\n",
              1e3 * ev.smoother.axis_rms_m.x(), 1e3 * ev.smoother.axis_rms_m.y(),
              1e3 * ev.smoother.axis_rms_m.z());
  if (ev.occluded.n)
    std::printf(
        "inside the occlusion: position RMS %.3f mm, yaw RMS %.3f mrad (%d poses)\n",
        1e3 * ev.occluded.position_rms_m, 1e3 * ev.occluded.yaw_rms_rad, ev.occluded.n);
  fs::remove_all(dir);
  return ev;
}

// pool_wall descends from 0.5 to 0.9 m between its passes; the simulated
// heave is second order and the IMU's specific force holds its acceleration,
// so every axis is consistent (the same figures as at constant depth below:
// with consistent models the error depends on the noise, not the path).
TEST(BatchSmoother, BeatsTheRawMotionCaptureOnPoolWall) {
  config::SystemConfig system;
  const std::string dir = Simulated("pool_wall", {"seed=1"}, &system);
  const Evaluation ev = Evaluate(dir, system);
  EXPECT_TRUE(ev.summary.converged) << ev.summary.message;
  EXPECT_TRUE(ev.summary.covariance_ok);
  EXPECT_GT(ev.summary.keyframes, 650);  // 70 s at 0.1 s
  // 0.22 mm against the motion capture's 1.73 mm (0.13, 0.12, 0.12 mm per
  // axis); bound at half the motion capture's, in 3-D.
  EXPECT_LT(ev.smoother.position_rms_m, 0.5 * ev.mocap_delayed.position_rms_m);
  // Yaw: 0.15 mrad against 2.0 mrad; bound at a quarter.
  EXPECT_LT(ev.smoother.yaw_rms_rad, 0.25 * ev.mocap_delayed.yaw_rms_rad);
  // 94.9 % of the keyframes within the χ²₆ 95 % bound (see below).
  EXPECT_GE(ev.nees_within_95, 0.90);
}

// Options::stop_on_predicted_decrease stops where Ceres would compute one
// more step only to find its cost change below the function tolerance and
// discard it: one linear solve fewer, the same estimate. The pool_wall
// (20 s, seed 1) from the motion capture's initial guess: without the rule
// 2 iterations, the third step discarded.
TEST(BatchSmoother, PredictedDecreaseStopSavesTheDiscardedStep) {
  config::SystemConfig system;
  const std::string dir = Simulated("pool_wall", {"seed=1", "duration_s=20"}, &system);
  SmootherInput in;
  std::string error;
  ASSERT_TRUE(ReadSmootherInput(dir, &in, &error)) << error;
  fs::remove_all(dir);
  BatchSmoother::Options options = BatchSmoother::Options::FromConfig(system);
  BatchSmoother::Summary with, without;
  BatchSmoother stopped(options);
  ASSERT_TRUE(stopped.Solve(in, &with)) << with.message;
  options.stop_on_predicted_decrease = false;
  BatchSmoother full(options);
  ASSERT_TRUE(full.Solve(in, &without)) << without.message;
  EXPECT_TRUE(with.converged) << with.message;
  EXPECT_TRUE(without.converged) << without.message;
  EXPECT_EQ(with.iterations, without.iterations);
  EXPECT_EQ(with.linear_solves + 1, without.linear_solves);
  // The same estimate: the step Ceres takes after is discarded, so the
  // states are those of the same last successful step, bit for bit.
  EXPECT_EQ(with.final_cost, without.final_cost);
  ASSERT_EQ(stopped.keyframes().size(), full.keyframes().size());
  for (size_t k = 0; k < full.keyframes().size(); ++k) {
    ASSERT_EQ(stopped.keyframes()[k].state.p_WB, full.keyframes()[k].state.p_WB) << k;
    ASSERT_EQ(stopped.keyframes()[k].pose_covariance, full.keyframes()[k].pose_covariance)
        << k;
  }
}

// At one depth (both passes at 0.5 m) the simulated IMU is consistent in
// every axis.
TEST(BatchSmoother, BeatsTheRawMotionCaptureAtConstantDepth) {
  config::SystemConfig system;
  const std::string dir = Simulated(
      "pool_wall",
      {"seed=1",
       "motion.waypoints=[[0.58, 1.0, 0.5, 1.5707963], [0.58, -1.0, 0.5, 1.5707963]]"},
      &system);
  const Evaluation ev = Evaluate(dir, system);
  EXPECT_TRUE(ev.summary.converged) << ev.summary.message;
  // 0.22 mm against 1.73 mm; bound at half.
  EXPECT_LT(ev.smoother.position_rms_m, 0.5 * ev.mocap_delayed.position_rms_m);
  EXPECT_LT(ev.smoother.yaw_rms_rad, 0.25 * ev.mocap_delayed.yaw_rms_rad);
  // Consistent covariance: 94.9 % of the 1401 keyframes within the χ²₆ 95 %
  // bound, mean NEES 5.87 (ideal 6). Bounds: ≥ 90 % (the figure) and
  // a mean within 25 % of 6 (the keyframe errors are correlated in time, so
  // the mean's spread is far above that of independent samples).
  EXPECT_GE(ev.nees_within_95, 0.90);
  EXPECT_NEAR(ev.nees_mean, 6.0, 1.5);
}

TEST(BatchSmoother, BridgesATwoSecondOcclusionWithTheImu) {
  config::SystemConfig system;
  const std::string dir = Simulated(
      "pool_wall", {"seed=1", "sensors.mocap_dropouts=[[30.0, 32.0]]"}, &system);
  const Evaluation ev = Evaluate(dir, system, 30.0, 32.0);
  EXPECT_TRUE(ev.summary.converged) << ev.summary.message;
  // Every truth stamp of the 70 s has a pose, the 2 s without mocap too,
  // and inside the gap the IMU keeps it within the motion capture's own
  // error (0.54 mm against 1.73 mm).
  EXPECT_EQ(ev.occluded.n, 200);
  EXPECT_LT(ev.occluded.position_rms_m, ev.mocap_delayed.position_rms_m);
  EXPECT_LT(ev.occluded.yaw_rms_rad, ev.mocap_delayed.yaw_rms_rad);
}

TEST(BatchSmoother, RefusesInputWithoutMotionCapture) {
  SmootherInput in;
  for (int k = 0; k < 10; ++k) {
    ImuSample s;
    s.stamp_ns = k * 10'000'000LL;
    in.imu.push_back(s);
  }
  BatchSmoother smoother((BatchSmoother::Options()));
  BatchSmoother::Summary summary;
  EXPECT_FALSE(smoother.Solve(in, &summary));
  EXPECT_NE(summary.message.find("motion-capture"), std::string::npos) << summary.message;
  Eigen::Isometry3d X;
  EXPECT_FALSE(smoother.PoseAt(0, &X));
}

TEST(BatchSmoother, OptionsNameTheFieldOutOfRange) {
  BatchSmoother::Options o;
  std::string error;
  EXPECT_TRUE(o.IsValid(&error)) << error;
  o.keyframe_interval_s = 0.0;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("keyframe_interval_s"), std::string::npos);
  o = BatchSmoother::Options();
  o.imu_noise.gyro_bias_walk_rad_s2_sqrt_s = 0.0;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("imu_noise"), std::string::npos);
  o = BatchSmoother::Options();
  o.initial_trust_region_radius = 0.0;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("initial_trust_region_radius"), std::string::npos);
}

}  // namespace
}  // namespace feeler::estimation
