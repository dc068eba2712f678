// The sliding window with tip contacts on wall patches, against the batch
// smoother and the simulator's truth.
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
#include "feeler/estimation/batch_smoother.h"
#include "feeler/estimation/window_estimator.h"
#include "feeler/pipeline/localise_log.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace feeler::estimation {
namespace {
namespace fs = std::filesystem;

struct SimulatedLog {
  config::SystemConfig system;
  SmootherInput input;  // with the contacts localised on the motion capture
  std::vector<std::vector<double>> truth_pose;    // stamp, x, y, z, qx, qy, qz, qw
  std::vector<Eigen::Vector3d> truth_contacts_W;  // true contact points
};

// Simulates `name` with `overrides`, reads its streams and localises its tip
// contacts with the motion capture, as `reconstruct` does before a solve.
SimulatedLog Simulate(const std::string& name,
                      const std::vector<std::string>& overrides) {
  SimulatedLog log;
  const std::string path =
      std::string(FEELER_SOURCE_DIR) + "/data/scenarios/" + name + ".yaml";
  sim::Scenario scenario;
  std::string error;
  EXPECT_TRUE(sim::LoadScenario(path, overrides, &scenario, &log.system, &error))
      << error;
  const std::string dir = (fs::temp_directory_path() / ("feeler_window_contacts_" + name +
                                                        "_" + std::to_string(::getpid())))
                              .string();
  fs::remove_all(dir);
  sim::SimulationOptions o;
  o.output_dir = dir;
  o.scenario_dir = sim::ScenarioDirectory(path);
  sim::SimulationSummary summary;
  EXPECT_TRUE(sim::Simulate(scenario, log.system, o, &summary)) << summary.error;
  EXPECT_TRUE(ReadSmootherInput(dir, &log.input, &error)) << error;
  pipeline::LocaliseLogOptions lo;
  lo.log_dir = dir;
  lo.config = log.system;
  lo.on_frame = [&log](const contact::FrameResult& f) {
    estimation::ContactMeasurement c;
    if (estimation::ContactFromFrame(f, &c)) log.input.contacts.push_back(c);
  };
  pipeline::LocaliseLogSummary ls;
  EXPECT_TRUE(pipeline::LocaliseLog(lo, &ls)) << ls.error;
  log.truth_pose = testing::ReadNumericCsv(dir + "/truth/pose.csv");
  for (const auto& r : testing::ReadNumericCsv(dir + "/truth/antenna.csv"))
    if (r[4] > 0.5 && std::isfinite(r[5]))
      log.truth_contacts_W.emplace_back(r[5], r[6], r[7]);
  fs::remove_all(dir);
  return log;
}

bool TruthAt(const std::vector<std::vector<double>>& truth, int64_t t_ns,
             Eigen::Quaterniond* q, Eigen::Vector3d* p) {
  auto it =
      std::lower_bound(truth.begin(), truth.end(), static_cast<double>(t_ns),
                       [](const std::vector<double>& r, double t) { return r[0] < t; });
  if (it == truth.end() || it == truth.begin()) return false;
  const std::vector<double>& a = *(it - 1);
  const std::vector<double>& b = *it;
  const double s = (static_cast<double>(t_ns) - a[0]) / (b[0] - a[0]);
  const Eigen::Quaterniond qa(a[7], a[4], a[5], a[6]), qb(b[7], b[4], b[5], b[6]);
  *q = qa.normalized().slerp(s, qb.normalized());
  *p = Eigen::Vector3d(a[1], a[2], a[3]) +
       s * (Eigen::Vector3d(b[1], b[2], b[3]) - Eigen::Vector3d(a[1], a[2], a[3]));
  return true;
}

// Pushes the streams in stamp order (contacts at their true instant) and
// solves at every keyframe and once at the end; calls `after_solve` after
// each solve.
template <typename F>
void Replay(const SmootherInput& in, WindowEstimator* w, F after_solve) {
  size_t im = 0, id = 0, ic = 0;
  WindowEstimator::Summary s;
  for (const ImuSample& imu : in.imu) {
    while (im < in.mocap.size() && in.mocap[im].stamp_ns <= imu.stamp_ns)
      w->Push(in.mocap[im++]);
    while (id < in.depth.size() && in.depth[id].stamp_ns <= imu.stamp_ns)
      w->Push(in.depth[id++]);
    while (ic < in.contacts.size() && in.contacts[ic].t_ns <= imu.stamp_ns)
      w->Push(in.contacts[ic++]);
    w->Push(imu);
    if (!w->SolveDue()) continue;
    EXPECT_TRUE(w->Solve(&s)) << s.message;
    after_solve(s);
  }
  EXPECT_TRUE(w->Solve(&s)) << s.message;
  after_solve(s);
}

// With a window longer than the log nothing is dropped, and the last solve
// is the batch's problem with contacts (the batch's patch merging turned off,
// the same keyframe interval, no initial priors). What differs: the
// preintegrations' linearisation bias (the window's estimate at the time,
// the batch's zero), the contact σ (evaluated at the estimate when the
// contact arrives, the batch's at the motion capture's and the final fit),
// and both solvers' stopping tolerance; the normal prior of a patch is made
// from all its contacts in both.
TEST(WindowEstimatorContacts, EqualsTheBatchSolutionWhenNothingIsDropped) {
  const SimulatedLog log = Simulate("pool_wall", {"seed=1", "duration_s=12"});
  ASSERT_GT(log.input.contacts.size(), 50u);
  BatchSmoother::Options bo = BatchSmoother::Options::FromConfig(log.system);
  bo.keyframe_interval_s = 0.1;
  bo.compute_covariance = false;
  bo.function_tolerance = 1e-6;                // converged, as the window's solves
  bo.contact.patches.merge_gate_sigma = 1e-9;  // no merges: the window has none
  // The window estimates every patch's normal: so does the batch here.
  bo.contact.hold_point_patch_normals = false;
  // The window's first keyframe is on the first IMU sample walked after the
  // first motion-capture sample arrives (its stamp is a latency after its
  // instant: one IMU sample later); the batch's on the sample at that
  // instant. Without the first motion-capture sample (which the window
  // cannot use) the batch's keyframes fall on the window's instants.
  SmootherInput batch_input = log.input;
  batch_input.mocap.erase(batch_input.mocap.begin());
  BatchSmoother batch(bo);
  BatchSmoother::Summary bs;
  ASSERT_TRUE(batch.Solve(batch_input, &bs)) << bs.message;
  EXPECT_TRUE(bs.converged) << bs.message;
  EXPECT_EQ(bs.patch_merges, 0);

  WindowEstimator::Options wo = WindowEstimator::Options::FromConfig(log.system);
  wo.window_keyframes = 1000;
  wo.initial_velocity_std_m_s = 0;
  wo.max_iterations = 100;
  wo.max_solve_time_s = 30.0;
  wo.compute_covariance = false;
  wo.contact.patches = bo.contact.patches;
  WindowEstimator window(wo);
  WindowEstimator::Summary last;
  Replay(log.input, &window, [&](const WindowEstimator::Summary& s) { last = s; });
  EXPECT_FALSE(last.has_prior);
  EXPECT_TRUE(last.converged) << last.BriefReport();
  EXPECT_EQ(window.statistics().contact_factors, bs.contact_factors);
  ASSERT_EQ(window.Patches().size(), batch.patches().size());
  EXPECT_GT(bs.contact_factors, 50);

  // The keyframes with the same stamps (the batch may have one more at the
  // end) are compared.
  double max_p = 0, max_q = 0;
  int common = 0;
  for (int k = 0; k < window.num_keyframes(); ++k) {
    const KeyframeState w = window.keyframe(k);
    const auto it = std::find_if(batch.keyframes().begin(), batch.keyframes().end(),
                                 [&w](const BatchSmoother::KeyframeEstimate& e) {
                                   return e.state.stamp_ns == w.stamp_ns;
                                 });
    if (it == batch.keyframes().end()) continue;
    const KeyframeState& b = it->state;
    ++common;
    max_p = std::max(max_p, (w.p_WB - b.p_WB).norm());
    max_q = std::max(max_q, common::so3::Log<double>(w.q_WB * b.q_WB.conjugate()).norm());
  }
  EXPECT_GE(common, window.num_keyframes() - 1);
  EXPECT_GE(common, bs.keyframes - 1);
  double max_n = 0, max_d = 0;
  const std::vector<WallPatch> wp = window.Patches();
  for (size_t j = 0; j < wp.size(); ++j) {
    const WallPatch& b = batch.patches()[j];
    max_n = std::max(max_n, std::acos(std::min(1.0, wp[j].n_W.dot(b.n_W))));
    // The planes at the batch patch's centroid (the batch's offset read out
    // from its centred block: d = d_c + n·c).
    max_d = std::max(max_d,
                     std::abs(wp[j].Distance(b.centroid_W) - b.Distance(b.centroid_W)));
  }
  std::printf(
      "window = batch with %d contacts on %zu patches: keyframes within %.3g m, %.3g "
      "rad; patches within %.3g rad, %.3g m; %s\n",
      bs.contact_factors, wp.size(), max_p, max_q, max_n, max_d,
      last.BriefReport().c_str());
  // Measured 0.14 mm, 30 µrad on the keyframes, 14.4 mrad and 0.41 mm on the
  // patches (5.7 mrad before the contacts took ψ through the elastica; the
  // batch at Options::function_tolerance 1e-4 instead: patch normals 40 mrad
  // apart, its line patches not converged). Larger than without contacts
  // (0.4 µm): the contact σ is evaluated with the patch normal when the
  // contact arrives (the batch: the fit over all contacts), which weights a
  // line patch's contacts differently, and a line patch's normal is held
  // about its line only by the 0.1 rad force prior. Bounds 2× the measured
  // on the keyframes and the offsets (within a third of the motion capture's
  // noise, 1 mm); 0.03 rad, 0.3 of the prior σ, on the normals.
  EXPECT_LT(max_p, 3e-4);
  EXPECT_LT(max_q, 1e-4);
  EXPECT_LT(max_n, 0.03);
  EXPECT_LT(max_d, 1e-3);
}

struct TruthFigures {
  double keyframe_rms_m = 0;
  double plane_rms_m = 0;
  double nees_within = 0;
  int keyframes = 0, contacts = 0, patches = 0;
};

// The window (defaults from the config: 10 keyframes at 10 Hz) with
// contacts over a scenario: each keyframe as it left the window, with the
// covariance it had then, and the patches' planes against the true contact
// points (the wall under the tip).
TruthFigures WindowAgainstTruth(const std::string& name,
                                const std::vector<std::string>& overrides) {
  const SimulatedLog log = Simulate(name, overrides);
  WindowEstimator::Options wo = WindowEstimator::Options::FromConfig(log.system);
  wo.max_solve_time_s = 1.0;  // results independent of the machine's load
  WindowEstimator window(wo);
  TruthFigures out;
  const int64_t warm_up_ns = log.input.imu.front().stamp_ns + 2'000'000'000LL;
  double sq = 0;
  int within = 0;
  Replay(log.input, &window, [&](const WindowEstimator::Summary&) {
    for (const BatchSmoother::KeyframeEstimate& e : window.marginalized()) {
      Eigen::Quaterniond q;
      Eigen::Vector3d p;
      if (e.state.stamp_ns < warm_up_ns ||
          !TruthAt(log.truth_pose, e.state.stamp_ns, &q, &p))
        continue;
      Eigen::Matrix<double, 6, 1> err;
      err << common::so3::Log<double>(q * e.state.q_WB.conjugate()), p - e.state.p_WB;
      sq += err.tail<3>().squaredNorm();
      ++out.keyframes;
      if (err.dot(e.pose_covariance.ldlt().solve(err)) <= 12.592) ++within;
    }
  });
  out.keyframe_rms_m = std::sqrt(sq / std::max(1, out.keyframes));
  out.nees_within = static_cast<double>(within) / std::max(1, out.keyframes);
  out.contacts = window.statistics().contact_factors;
  const std::vector<WallPatch> patches = window.Patches();
  out.patches = static_cast<int>(patches.size());
  // Each true contact point against the patch whose centroid is nearest.
  double plane_sq = 0;
  int plane_n = 0;
  for (const Eigen::Vector3d& c : log.truth_contacts_W) {
    const WallPatch* best = nullptr;
    double best_d = 1e9;
    for (const WallPatch& P : patches) {
      const double d = (P.centroid_W - c).norm();
      if (d < best_d) best_d = d, best = &P;
    }
    if (best == nullptr || best_d > best->radius_m + 0.01) continue;
    plane_sq += best->Distance(c) * best->Distance(c);
    ++plane_n;
  }
  out.plane_rms_m = std::sqrt(plane_sq / std::max(1, plane_n));
  std::printf(
      "%s window with contacts: %d keyframes as they left, position RMS %.3f mm, "
      "NEES within chi2_6 95%%: %.1f %%; %d contacts on %d patches, true contact points "
      "to their patch RMS %.3f mm (%d)\n",
      name.c_str(), out.keyframes, 1e3 * out.keyframe_rms_m, 100 * out.nees_within,
      out.contacts, out.patches, 1e3 * out.plane_rms_m, plane_n);
  return out;
}

// Bounds: the batch's trajectory goal (0.35 mm), the true contact points
// within `plane_rms_m` of their patch (1 mm on planar walls: the contact
// noise is ~1 mm per contact, the map goal 0.5 mm over a whole log); the
// NEES share of keyframes with the covariance they had on leaving.
void ExpectTracks(const TruthFigures& f, double plane_rms_m = 1.0e-3) {
  EXPECT_GT(f.keyframes, 150);
  EXPECT_GT(f.contacts, 80);  // pillar: 94 in 50 s
  EXPECT_GT(f.patches, 0);
  EXPECT_LT(f.keyframe_rms_m, 0.35e-3);
  EXPECT_LT(f.plane_rms_m, plane_rms_m);
  EXPECT_GE(f.nees_within, 0.85);
}

TEST(WindowEstimatorContacts, TracksPoolWallAgainstTheTruth) {
  ExpectTracks(WindowAgainstTruth("pool_wall", {"seed=1", "duration_s=25"}));
}

TEST(WindowEstimatorContacts, TracksTheCornerAgainstTheTruth) {
  ExpectTracks(WindowAgainstTruth("corner", {"duration_s=25"}));
}

TEST(WindowEstimatorContacts, TracksThePillarAgainstTheTruth) {
  // The whole 50 s: the pillar is touched later than the flat walls.
  // A plane through an arc of the 0.25 m cylinder: an arc of ±3 cm (a tap
  // sequence) leaves the plane by up to a²/2R = 1.8 mm at its ends; measured
  // 1.037 mm on 4 patches.
  ExpectTracks(WindowAgainstTruth("pillar", {}), 1.5e-3);
}

}  // namespace
}  // namespace feeler::estimation
