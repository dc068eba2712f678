// The sliding window when every solve is cut by its time cap: a loaded
// machine's case, made certain by a cap far below one iteration's time.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "common/scenario_run.h"
#include "common/truth.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/estimation/window_estimator.h"
#include "feeler/pipeline/localise_log.h"

namespace feeler::estimation {
namespace {

// pool_wall (seed 1, 20 s) with its tip contacts localised on the motion
// capture, replayed as it arrives, solving at every keyframe with a 0.1 ms
// cap: one iteration (its Jacobian evaluation and linear solve) takes
// ≳ 0.2 ms on any machine, so every solve is cut after its first step. Each
// keyframe as it leaves the window against the truth, after a 2 s warm-up.
TEST(WindowEstimatorTimeCap, TracksPoolWallWhenEverySolveIsCut) {
  const testing::ScenarioRun& run =
      testing::Simulated("pool_wall", {"seed=1", "duration_s=20"});
  ASSERT_TRUE(run.ok) << run.error;
  SmootherInput in;
  std::string error;
  ASSERT_TRUE(ReadSmootherInput(run.dir, &in, &error)) << error;
  pipeline::LocaliseLogOptions lo;
  lo.log_dir = run.dir;
  lo.config = run.system;
  lo.on_frame = [&in](const contact::FrameResult& f) {
    ContactMeasurement c;
    if (ContactFromFrame(f, &c)) in.contacts.push_back(c);
  };
  pipeline::LocaliseLogSummary ls;
  ASSERT_TRUE(pipeline::LocaliseLog(lo, &ls)) << ls.error;
  const std::vector<testing::TruthPoseRow> truth = testing::ReadTruthPoses(run.dir);
  ASSERT_FALSE(truth.empty());

  WindowEstimator::Options o = WindowEstimator::Options::FromConfig(run.system);
  o.max_solve_time_s = 1e-4;
  WindowEstimator window(o);
  const int64_t warm_up_ns = in.imu.front().stamp_ns + 2'000'000'000LL;
  int solves = 0, cut = 0, before_first_step = 0, more_steps = 0, keyframes = 0;
  double sq_m2 = 0, max_m = 0;
  WindowEstimator::Summary s;
  size_t im = 0, id = 0, ic = 0;
  for (const ImuSample& imu : in.imu) {
    while (im < in.mocap.size() && in.mocap[im].stamp_ns <= imu.stamp_ns)
      window.Push(in.mocap[im++]);
    while (id < in.depth.size() && in.depth[id].stamp_ns <= imu.stamp_ns)
      window.Push(in.depth[id++]);
    while (ic < in.contacts.size() && in.contacts[ic].t_ns <= imu.stamp_ns)
      window.Push(in.contacts[ic++]);
    window.Push(imu);
    if (!window.SolveDue()) continue;
    ASSERT_TRUE(window.Solve(&s)) << s.message;
    ++solves;
    // Cut by the cap, or stopped as converged after its one step (a taken
    // step that matched its model).
    if (s.hit_cap || (s.converged && s.iterations == 1)) ++cut;
    if (s.hit_cap && s.iterations == 0) ++before_first_step;
    if (s.iterations > 1) ++more_steps;
    for (const BatchSmoother::KeyframeEstimate& e : window.marginalized()) {
      if (e.state.stamp_ns < warm_up_ns) continue;
      // The truth row nearest the keyframe (truth/pose.csv is at the IMU's
      // instants, which the keyframes are on).
      const auto it = std::lower_bound(
          truth.begin(), truth.end(), e.state.stamp_ns,
          [](const testing::TruthPoseRow& r, int64_t t) { return r.stamp_ns < t; });
      if (it == truth.end() || it->stamp_ns != e.state.stamp_ns) continue;
      const double err_m = (it->X_WB.translation() - e.state.p_WB).norm();
      sq_m2 += err_m * err_m;
      max_m = std::max(max_m, err_m);
      ++keyframes;
    }
  }
  const double rms_m = std::sqrt(sq_m2 / std::max(1, keyframes));
  std::printf(
      "pool_wall, 0.1 ms cap: %d solves, %d cut by the cap or converged in one step (%d "
      "before their first "
      "step), %d of more than one step; %d keyframes as they left, position RMS %.3f "
      "mm, max %.3f mm\n",
      solves, cut, before_first_step, more_steps, keyframes, 1e3 * rms_m, 1e3 * max_m);
  // Every solve stops after its first step (the cap, or converged: a taken
  // step that matched its model), never before (Ceres' own
  // cap, which the window used before, stopped all but 4 of the 200 before
  // it here: the window then ran on the IMU alone, 20 m RMS off). Not cut:
  // the first solve, over the first keyframe and its initial prior alone,
  // which starts at its minimum (0 steps).
  EXPECT_EQ(before_first_step, 0);
  EXPECT_EQ(more_steps, 0);
  EXPECT_GE(cut, solves - 1);
  EXPECT_GT(keyframes, 150);  // 18 s at 10 Hz
  // Bounds: the window's trajectory goal (0.45 mm RMS; 0.20 mm measured, the
  // whole log's window figure is 0.22 mm) and 2 mm at worst (0.43 mm
  // measured), twice the motion capture's per-sample σ (1 mm). A diverged
  // window is metres to kilometres off.
  EXPECT_LT(rms_m, 0.45e-3);
  EXPECT_LT(max_m, 2e-3);
}

}  // namespace
}  // namespace feeler::estimation
