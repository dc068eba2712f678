#include "feeler/pipeline/online.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <thread>
#include <vector>

#include "common/scenario_run.h"
#include "feeler/sensors/haptic_frame.h"
#include "feeler/sim/simulator.h"
#include "pipeline/online_feeder.h"

namespace feeler::pipeline {
namespace {

struct OnlineRun {
  std::vector<testing::OnlineFeeder::Pair> pairs;
  Online::Pose pose;
  int64_t true_stamp_ns = 0;
  Eigen::Isometry3d X_WB_true;
  Online::Stats stats;
  int64_t map_points = 0;
};

// pool_wall for `duration_s`, fed to an Online with `options` (system from
// the scenario).
// The pool_wall simulator for `duration_s`, its system in `*sys` (null with
// a test failure when it cannot be made).
std::unique_ptr<sim::Simulator> PoolWall(double duration_s, config::SystemConfig* sys) {
  sim::Scenario sc;
  std::string error;
  EXPECT_TRUE(sim::LoadScenario(testing::ScenarioPath("pool_wall"),
                                {"duration_s=" + std::to_string(duration_s)}, &sc, sys,
                                &error))
      << error;
  auto simulator = sim::Simulator::Create(sc, *sys, "", &error);
  EXPECT_NE(simulator, nullptr) << error;
  return simulator;
}

OnlineRun RunPoolWall(Online::Options options, double duration_s) {
  config::SystemConfig sys;
  OnlineRun run;
  auto simulator = PoolWall(duration_s, &sys);
  if (!simulator) return run;
  options.system = sys;
  Online online(options);
  testing::OnlineFeeder feeder(&online);
  simulator->AddListener(&feeder);
  while (simulator->Step()) {
  }
  EXPECT_TRUE(simulator->error().empty()) << simulator->error();
  if (!options.solve_thread) {
    online.Solve();
  } else {
    // The worker drains the queue within a few of its 10 ms periods: wait
    // until the fused cloud has not changed for 0.5 s (50 periods), at most 20 s.
    size_t points = online.MapSnapshot().size();
    int stable = 0;
    for (int i = 0; i < 1000 && stable < 25; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      const size_t now = online.MapSnapshot().size();
      stable = now == points && now > 0 ? stable + 1 : 0;
      points = now;
    }
  }
  run.pairs = feeder.pairs;
  run.pose = online.LatestPose();
  run.true_stamp_ns = feeder.true_stamp_ns;
  run.X_WB_true = feeder.X_WB_true;
  run.stats = online.stats();
  run.map_points = static_cast<int64_t>(online.MapSnapshot().size());
  return run;
}

double Median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Online::Reset starts a new stream with a new decoder, whose first zero
// window is window 1 again. With the FT zero's start modelled
// (contact.model_ft_zero) on calib_yaw, which turns from its first frame
// (the free rod's share of the zero ≈ 3 mN·m), the same log fed twice with
// a reset between must give the second stream the first's b on every frame
// (to 1e-9 N·m: the reset makes the contact filter anew, and nothing else
// of the old stream enters b). The reset used to keep the old stream's zero
// window shut (its index 1: b learnt as with the zero taken at rest); with
// only that mended, the filters' other state (the θ filter, the gates' last
// frame) still put b 1.0 mN·m off the first stream's after the window.
TEST(Online, AResetStartsTheNewStreamAsAFreshOne) {
  sim::Scenario sc;
  config::SystemConfig sys;
  std::string error;
  ASSERT_TRUE(sim::LoadScenario(testing::ScenarioPath("calib_yaw"), {"duration_s=1.5"},
                                &sc, &sys, &error))
      << error;
  sys.contact.model_ft_zero = true;
  Online::Options options;
  options.system = sys;
  Online online(options);
  std::vector<std::vector<double>> b(2);
  for (int stream = 0; stream < 2; ++stream) {
    if (stream == 1) online.Reset();
    auto simulator = sim::Simulator::Create(sc, sys, "", &error);
    ASSERT_NE(simulator, nullptr) << error;
    testing::OnlineFeeder feeder(&online);
    simulator->AddListener(&feeder);
    while (simulator->Step()) {
    }
    ASSERT_TRUE(simulator->error().empty()) << simulator->error();
    for (const auto& p : feeder.pairs) b[stream].push_back(p.ft_bias);
  }
  const size_t window = static_cast<size_t>(sys.decoder.bias_samples);
  ASSERT_EQ(b[0].size(), b[1].size());
  ASSERT_GT(b[0].size(), window + 20);
  // The first stream's b is the modelled share, well away from 0.
  EXPECT_GT(std::abs(b[0][window + 10]), 1e-3);
  for (size_t i = 0; i < b[0].size(); ++i)
    ASSERT_NEAR(b[1][i], b[0][i], 1e-9) << "frame " << i;
}

TEST(Online, ContactsLieOnTheTouchedPointsOfPoolWall) {
  const OnlineRun run = RunPoolWall(Online::Options(), 30.0);
  std::vector<double> errors;
  int online_only = 0, truth_contacts = 0;
  for (const auto& p : run.pairs) {
    truth_contacts += p.truth_contact;
    if (!p.online_contact) continue;
    if (!p.truth_contact) {
      ++online_only;
      continue;
    }
    errors.push_back((p.p_WC - p.p_WC_true).norm());
  }
  ASSERT_GT(truth_contacts, 100);
  const double median_mm = 1e3 * Median(errors);
  std::printf(
      "online contacts: %zu of %d true contact frames, %d false, median %.2f mm\n",
      errors.size(), truth_contacts, online_only, median_mm);
  // The online detector needs a few frames of load to start a tap (the
  // offline refinement adds them back): at least 80 % of the true contact
  // frames are found (86 % measured), almost none in free water. Offline the
  // error is 1.0 mm median; online the pose is the raw motion capture
  // interpolated, not smoothed over ±0.15 s (1 mm and 2 mrad noise, ≈ 1.5 mm
  // per axis at the tip): median within 3 mm (2.6 measured).
  EXPECT_GT(errors.size(), 0.8 * truth_contacts);
  EXPECT_LT(online_only, 0.05 * errors.size());
  EXPECT_LT(median_mm, 3.0);
  EXPECT_GT(run.map_points, 20);
  EXPECT_EQ(run.stats.queue_dropped, 0);
}

TEST(Online, WindowPoseFollowsTheTruePoseWithItsCovariance) {
  const OnlineRun run = RunPoolWall(Online::Options(), 10.0);
  ASSERT_TRUE(run.pose.valid);
  EXPECT_TRUE(run.pose.from_window);
  EXPECT_GT(run.stats.solves, 50);  // 10 Hz keyframes for 10 s
  // The newest IMU sample and the newest true pose are within 10 ms; at the
  // ROV's 0.1 m/s that is 1 mm, on top of the window's 0.2 mm RMS: 5 mm.
  EXPECT_LT(std::abs(run.pose.stamp_ns - run.true_stamp_ns), 20'000'000);
  EXPECT_LT((run.pose.X_WB.translation() - run.X_WB_true.translation()).norm(), 5e-3);
  const double sigma_p = std::sqrt(run.pose.cov.bottomRightCorner<3, 3>().trace());
  EXPECT_GT(sigma_p, 0.0);
  EXPECT_LT(sigma_p, 5e-3);
}

// The online window pose after every Solve against the true pose at its
// instant (the newest IMU sample's, a simulator step), on pool_wall.
struct PoseTrack {
  double rms_m = NAN;  // position error over the poses after 2 s
  double nees = NAN;   // mean position NEES (3 dof) over the same
  int poses = 0;
  size_t patches = 0;
  int64_t contacts = 0;
  // The true contacts' errors, placed with the motion capture and with the
  // window (LatestWindowContact): medians (m) and count.
  double mocap_contact_median_m = NAN, window_contact_median_m = NAN;
  int64_t window_contacts = 0;
};

struct TruthLog : sim::SimulationListener {
  std::map<int64_t, Eigen::Isometry3d> X_WB;
  void OnTruePose(int64_t stamp_ns, const Eigen::Isometry3d& pose) override {
    X_WB[stamp_ns] = pose;
  }
};

PoseTrack TrackPoolWall(Online::Options options, double duration_s) {
  PoseTrack track;
  config::SystemConfig sys;
  auto simulator = PoolWall(duration_s, &sys);
  if (!simulator) return track;
  options.system = sys;
  Online online(options);
  testing::OnlineFeeder feeder(&online);
  feeder.solve = false;
  TruthLog truth;
  simulator->AddListener(&feeder);
  simulator->AddListener(&truth);
  double sum2 = 0.0, nees = 0.0;
  int64_t first_ns = -1;
  int64_t window_count = 0;
  std::vector<double> mocap_errors, window_errors;
  while (simulator->Step()) {
    contact::ContactPoint c;
    if (online.window_contact_count() > window_count && online.LatestWindowContact(&c) &&
        !feeder.pairs.empty()) {
      window_count = online.window_contact_count();
      const testing::OnlineFeeder::Pair& p = feeder.pairs.back();
      if (p.stamp_ns == c.stamp_ns && p.truth_contact && p.online_contact) {
        mocap_errors.push_back((p.p_WC - p.p_WC_true).norm());
        window_errors.push_back((c.p_WC - p.p_WC_true).norm());
      }
    }
    if (!online.SolveDue()) continue;
    const int64_t solves = online.stats().solves;
    online.Solve();
    if (online.stats().solves == solves) continue;  // no keyframe solved
    const Online::Pose pose = online.LatestPose();
    if (!pose.valid || !pose.from_window) continue;
    if (first_ns < 0) first_ns = pose.stamp_ns;
    if (pose.stamp_ns - first_ns < 2'000'000'000) continue;  // the start-up
    auto it = truth.X_WB.find(pose.stamp_ns);
    if (it == truth.X_WB.end()) continue;
    const Eigen::Vector3d e = pose.X_WB.translation() - it->second.translation();
    sum2 += e.squaredNorm();
    const Eigen::Matrix3d P = pose.cov.bottomRightCorner<3, 3>();
    if (P.trace() > 0) nees += e.dot(P.ldlt().solve(e));
    ++track.poses;
    truth.X_WB.erase(truth.X_WB.begin(), it);
  }
  if (track.poses > 0) {
    track.rms_m = std::sqrt(sum2 / track.poses);
    track.nees = nees / track.poses;
  }
  track.patches = online.WallPatches().size();
  track.contacts = online.stats().contacts;
  track.window_contacts = online.window_contact_count();
  track.mocap_contact_median_m = Median(mocap_errors);
  track.window_contact_median_m = Median(window_errors);
  return track;
}

TEST(Online, WindowFusesTheContactsIntoItsPoseAndPatches) {
  Online::Options without;
  without.window_contacts = false;
  const PoseTrack a = TrackPoolWall(without, 30.0);
  const PoseTrack b = TrackPoolWall(Online::Options(), 30.0);
  std::printf(
      "online window pose, pool_wall 30 s: without contacts %.3f mm RMS, NEES %.2f "
      "(%d poses); with %.3f mm, NEES %.2f (%d poses, %zu patches, %lld contacts)\n",
      a.rms_m * 1e3, a.nees, a.poses, b.rms_m * 1e3, b.nees, b.poses, b.patches,
      static_cast<long long>(b.contacts));
  std::printf(
      "online contacts against the truth: median %.3f mm with the motion capture's pose, "
      "%.3f mm with the window's (%lld of %lld placed)\n",
      b.mocap_contact_median_m * 1e3, b.window_contact_median_m * 1e3,
      static_cast<long long>(b.window_contacts), static_cast<long long>(b.contacts));
  ASSERT_GT(a.poses, 200);  // 10 Hz keyframes over 28 s
  ASSERT_GT(b.poses, 200);
  EXPECT_EQ(a.patches, 0u);
  EXPECT_GT(b.patches, 0u);
  // The newest pose is a filter's (no later keyframe smooths it). The
  // solve's 4 ms time cap makes the runs depend on the machine's load:
  // measured without/with the contacts 0.432/0.438 mm (NEES 2.82/2.89) and
  // 0.439/0.422 mm (2.91/2.68). The contacts must not degrade it: within
  // 10 % (a contact factor on the wrong keyframe or instant would add
  // millimetres), NEES under 3² (3 for a consistent estimate).
  EXPECT_LT(b.rms_m, 1.1 * a.rms_m);
  EXPECT_LT(b.nees, 3.0 * 3.0);
  // Every contact after the window's first keyframes is placed with its pose
  // too (the first tap comes after them).
  EXPECT_GT(b.window_contacts, 0.95 * b.contacts);
  // The window's pose (IMU, motion capture and contacts fused) against the
  // raw motion capture interpolated: median 0.868 against 2.599 mm measured
  // (ratio 0.33); bound 0.6, still failing for a placement that kept the
  // motion capture's noise (ratio ≈ 1).
  EXPECT_LT(b.window_contact_median_m, 0.6 * b.mocap_contact_median_m);
}

TEST(Online, WorkerThreadGivesTheCallersContactsAndMap) {
  Online::Options worker;
  worker.solve_thread = true;
  const OnlineRun a = RunPoolWall(Online::Options(), 12.0);
  const OnlineRun b = RunPoolWall(worker, 12.0);
  // The frame path is the same in both modes: the same contacts, bit for bit.
  ASSERT_EQ(a.pairs.size(), b.pairs.size());
  int same = 0, contacts = 0;
  for (size_t i = 0; i < a.pairs.size(); ++i) {
    contacts += a.pairs[i].online_contact;
    same += a.pairs[i].online_contact == b.pairs[i].online_contact &&
            a.pairs[i].p_WC == b.pairs[i].p_WC;
  }
  ASSERT_GT(contacts, 50);
  EXPECT_EQ(same, static_cast<int>(a.pairs.size()));
  EXPECT_EQ(a.map_points, b.map_points);
  EXPECT_GT(b.stats.solves, 0);
  EXPECT_TRUE(b.pose.valid);
}

TEST(Online, FramesWithoutMotionCaptureAreCountedAndNotLocalised) {
  Online online{Online::Options()};
  const std::string frame = sensors::EncodeHapticFrame(
      {0.0, 0.0, 0.0, 0.0, 0.0, 0.0}, 2048, 2048, false, sensors::FrameLimits());
  int released = 0;
  for (int k = 0; k < 60; ++k)
    released += online.PushHaptic(1'000'000'000 + k * 13'000'000, frame);
  const Online::Stats s = online.stats();
  EXPECT_EQ(s.haptic_frames, 60);
  EXPECT_EQ(s.haptic_rejected + released, 60);
  EXPECT_EQ(s.no_pose, released);
  EXPECT_EQ(s.contacts, 0);
  contact::ContactPoint c;
  EXPECT_FALSE(online.LatestContact(&c));
  EXPECT_FALSE(online.LatestPose().valid);
  EXPECT_EQ(online.PushHaptic(2'000'000'000, "12345"), 0);  // too short
  EXPECT_EQ(online.stats().haptic_rejected, s.haptic_rejected + 1);
}

TEST(Online, InvalidOptionsAreNamed) {
  Online::Options o;
  o.queue_capacity = 1;
  std::string error;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("queue_capacity"), std::string::npos) << error;
  EXPECT_DEATH(Online{o}, "queue_capacity");
}

}  // namespace
}  // namespace feeler::pipeline
