// Mocap-free reconstruction (`reconstruct --poses free`): the sliding window
// over IMU, depth and contacts on the walls touched in the first 20 s of
// motion capture, held fixed; the first 60 s of pool_wall_long (its own seed)
// against its ground truth.
#include "feeler/estimation/mocap_free.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "../common/reconstruct_run.h"
#include "../common/scenario_run.h"
#include "common/temp_dir.h"
#include "feeler/pipeline/reconstruct.h"

namespace feeler::pipeline {
namespace {

// `scenario` cut to `duration_s` (its own seed), reconstructed with
// `--poses free --mocap-start S` and evaluated against its truth.
testing::ReconstructRun ReconstructFree(const std::string& duration_s,
                                        const testing::TempDir& out,
                                        const std::string& scenario = "pool_wall_long",
                                        double mocap_start_s = 20.0) {
  const testing::ScenarioRun& run =
      testing::Simulated(scenario, {"duration_s=" + duration_s});
  if (!run.ok) {
    testing::ReconstructRun failed;
    failed.error = run.error;
    return failed;
  }
  ReconstructOptions o;
  o.poses = PoseMode::kFree;
  o.mocap_start_s = mocap_start_s;
  return testing::ReconstructEvaluated(run.dir, out.str(), {}, o);
}

// The along-wall σ that the Gauss–Markov velocity prior alone allows after t
// seconds without a measurement of that direction: the position of a
// velocity of stationary σ_v and time constant τ diffuses as
// var = 2 σ_v² τ (t − τ (1 − e^(−t/τ))) (reconstruct's 0.1 m/s, 10 s). The
// IMU tightens it a little (its tilt drift, from the gyro's bias walk, lets
// the along-wall velocity go within seconds).
double MotionPriorAlongWallStd(double t_s) {
  const double sigma_v = 0.1, tau = 10.0;
  return std::sqrt(2.0 * sigma_v * sigma_v * tau *
                   (t_s - tau * (1.0 - std::exp(-t_s / tau))));
}

TEST(MocapFree, PoolWallHoldsTheWallNormalAndYawAndLetsTheAlongWallSigmaGrow) {
  testing::TempDir out("mocap_free");
  const testing::ReconstructRun r = ReconstructFree("60", out);
  ASSERT_TRUE(r.ok) << r.error;
  ASSERT_EQ(r.summary.estimator.used, PoseMode::kFree) << r.summary.estimator.warning;
  const evaluation::ReconstructionAccuracy& a = r.summary.accuracy;
  const evaluation::PoseErrorSample& f = a.final_pose;
  std::printf(
      "pool_wall_long free, %.1f s: wall-normal %.2f ± %.2f mm, along-wall %.1f ± "
      "%.1f mm, yaw %.3f ± %.3f deg, z %.2f mm; start along-wall σ %.2f mm\n",
      f.t_s, f.wall_normal_error_m * 1e3, f.wall_normal_std_m * 1e3,
      f.along_wall_error_m * 1e3, f.along_wall_std_m * 1e3, f.yaw_error_rad * 180 / M_PI,
      f.yaw_std_rad * 180 / M_PI, f.error_W.z() * 1e3,
      a.pose_series.empty() ? NAN : a.pose_series[0].along_wall_std_m * 1e3);
  // The motion capture after the start is ignored: 40 s at 100 Hz.
  EXPECT_GT(r.summary.estimator.mocap_ignored, 3900);
  // One wall, fitted in the start phase.
  EXPECT_EQ(r.summary.estimator.free_walls.size(), 1u);
  EXPECT_GT(f.t_s, 55.0);
  // The wall-normal error at the end: measured 4.3 mm with σ 3.1 mm (seed 1; 5.7 mm
  // with the start wall fitted to contacts localised at rest;
  // the newest keyframes are not smoothed yet; 5.8 mm, σ 5.3 mm, before the
  // marginalization kept the along-wall direction). It was 10.8 mm (σ 7.1) with
  // the former workaround of all contact σ × 10, and the bound 1.5 cm; back
  // to 1 cm with the contacts at their own σ, and the error must be
  // consistent with the estimator's own σ (within 3σ). Issue 14's 5 mm is for
  // the smoothed map, not this newest pose.
  EXPECT_LT(std::abs(f.wall_normal_error_m), 10e-3);
  EXPECT_LT(std::abs(f.wall_normal_error_m), 3.0 * f.wall_normal_std_m);
  // The yaw: measured −0.01° with σ 0.17° after 40 s on the gyro; the
  // issue's 0.5°.
  EXPECT_LT(std::abs(f.yaw_error_rad), 0.5 * M_PI / 180);
  // Nothing holds the position along the wall: its σ grows from the start
  // phase's (motion capture) and exceeds the wall-normal one.
  ASSERT_GE(a.pose_series.size(), 1u);
  EXPECT_GT(f.along_wall_std_m, 10.0 * a.pose_series[0].along_wall_std_m);
  EXPECT_GT(f.along_wall_std_m, 5.0 * f.wall_normal_std_m);
  // ... as the motion prior lets it (no more: the prior's cut of the
  // direction in the marginalization made it 17.9 m here), and the error is
  // within it.
  EXPECT_LT(f.along_wall_std_m, 1.5 * MotionPriorAlongWallStd(f.t_s - 20.0));
  EXPECT_LT(std::abs(f.along_wall_error_m), 3.0 * f.along_wall_std_m);
}

// Three minutes: the contacts must not turn the yaw beyond what the gyro
// alone allows. Measured (seed 1): yaw −0.58° (σ 0.76°), wall-normal 4.5 mm
// (σ 7.5 mm), along-wall −2.18 m (σ 5.16 m) (−0.47° and 4.6 mm with the start wall
// fitted to contacts localised at rest);
// with no contact factor the yaw is −1.13° at 180 s; with the contact
// factor's σ frozen at attachment (the angles' noise pulling the yaw, see
// FixedPlaneContactFactor) −7.3° with 68 mm, and with σ × 10 on all contacts
// (the former workaround) −1.02° with 9.4 mm. The gyro's bias walk
// (1e-5 rad/s/√s) over the 160 s after the start phase allows
// 1e-5 · 160^1.5 / √3 = 0.67° (1σ): the bound is 2° (3σ), and the wall-normal
// one the tip's lever (0.55 m) times it, 2 cm.
TEST(MocapFree, PoolWallYawStaysWithinTheGyrosDriftAfterThreeMinutes) {
  testing::TempDir out("mocap_free_180");
  const testing::ReconstructRun r = ReconstructFree("180", out);
  ASSERT_TRUE(r.ok) << r.error;
  ASSERT_EQ(r.summary.estimator.used, PoseMode::kFree) << r.summary.estimator.warning;
  const evaluation::PoseErrorSample& f = r.summary.accuracy.final_pose;
  std::printf("pool_wall_long free, %.1f s: wall-normal %.2f mm, yaw %.3f deg\n", f.t_s,
              f.wall_normal_error_m * 1e3, f.yaw_error_rad * 180 / M_PI);
  EXPECT_GT(f.t_s, 175.0);
  EXPECT_LT(std::abs(f.yaw_error_rad), 2.0 * M_PI / 180);
  EXPECT_LT(std::abs(f.wall_normal_error_m), 20e-3);
  EXPECT_LT(std::abs(f.yaw_error_rad), 3.0 * f.yaw_std_rad);
  // The along-wall σ is honest each minute: it is there (the covariance did
  // not fail), it grows as the motion prior's random walk (between 0.2 and
  // 1.5 times it: the IMU tightens it by 10–40 %, scripts/mocap_free_covariance.py),
  // and the error is within 3σ. Before, it read 0.7–1400 m, or 0.
  std::vector<evaluation::PoseErrorSample> samples = r.summary.accuracy.pose_series;
  samples.push_back(f);
  for (const evaluation::PoseErrorSample& p : samples) {
    if (p.t_s < 60.0) continue;
    const double prior = MotionPriorAlongWallStd(p.t_s - 20.0);
    EXPECT_GT(p.along_wall_std_m, 0.2 * prior) << p.t_s << " s";
    EXPECT_LT(p.along_wall_std_m, 1.5 * prior) << p.t_s << " s";
    EXPECT_LT(std::abs(p.along_wall_error_m), 3.0 * p.along_wall_std_m) << p.t_s << " s";
  }
}

// The corner, 3 minutes with the motion capture for the first 45 s: the
// position along each wall drifts while the other one is followed (σ ≈ 1 m
// after 30 s: the along-wall velocity is held by the motion prior only), so
// that a fixed 0.3 m gate lost the walls within two minutes (corner_long:
// 2500–2900 of ≈ 3200 contacts unmatched after 10 min). The gate on the
// Mahalanobis distance grows with that σ: the contacts stay associated and
// the errors stay within the estimator's σ.
TEST(MocapFree, CornerKeepsItsContactsOnBothWallsAsTheAlongWallPositionDrifts) {
  testing::TempDir out("mocap_free_corner");
  const testing::ReconstructRun r = ReconstructFree("180", out, "corner_long", 45.0);
  ASSERT_TRUE(r.ok) << r.error;
  ASSERT_EQ(r.summary.estimator.used, PoseMode::kFree) << r.summary.estimator.warning;
  const EstimatorReport& e = r.summary.estimator;
  const evaluation::PoseErrorSample& f = r.summary.accuracy.final_pose;
  std::printf(
      "corner_long free, %.1f s: x %.1f ± %.1f mm, y %.1f ± %.1f mm, yaw %.3f ± %.3f "
      "deg; "
      "contacts %d used, %d unused\n",
      f.t_s, f.error_W.x() * 1e3, f.std_W.x() * 1e3, f.error_W.y() * 1e3,
      f.std_W.y() * 1e3, f.yaw_error_rad * 180 / M_PI, f.yaw_std_rad * 180 / M_PI,
      e.contact_factors, e.contacts_unused);
  EXPECT_EQ(e.free_walls.size(), 2u);
  EXPECT_GT(f.t_s, 175.0);
  // Unmatched: the few frames whose normal is off both walls' (the corner's
  // vertex) and outliers; was 37 % at 180 s.
  EXPECT_LT(e.contacts_unused, 0.05 * (e.contact_factors + e.contacts_unused));
  EXPECT_LT(std::abs(f.error_W.x()), 3.0 * f.std_W.x());
  EXPECT_LT(std::abs(f.error_W.y()), 3.0 * f.std_W.y());
  EXPECT_LT(std::abs(f.yaw_error_rad), 3.0 * f.yaw_std_rad);
}

// corner_dwell, 3 minutes (its own seed, 3): the start along both walls with
// the motion capture for 45 s, then taps on both walls from one place with
// the place and the heading varied (each sweep touches both, so x and y are
// measured every 2 s and the changing levers let the contacts see the yaw).
// The start walls: localised with the ROV at rest, the start's taps
// (0.08 m/s) put the walls 1.4-2.1 mm nearer and turned the second by
// 2.8-2.9 mrad (seeds 1, 2), and on this seed one tap 13-46 mm inside the second wall at
// its far turnaround took that wall 7.9 mm off, turned by 12 mrad; the errors at 120 s
// and 180 s were then +17.5 and +20.6 mm in y (σ 1.6, 1.9 mm), the pose NEES 751. With
// the start's velocity in the contact pass and the robust line fit: 0.4 mm and 0.7 mrad
// at most (seeds 1-3), y −1.0 and +2.2 mm, x −1.6 and +2.0 mm (σ 2.5, 7.9 mm), yaw −0.36°
// (σ 0.30°), NEES 8.7.
TEST(MocapFree, CornerDwellFindsBothWallsAndHoldsBothHorizontalCoordinates) {
  testing::TempDir out("mocap_free_dwell");
  const testing::ReconstructRun r = ReconstructFree("180", out, "corner_dwell", 45.0);
  ASSERT_TRUE(r.ok) << r.error;
  ASSERT_EQ(r.summary.estimator.used, PoseMode::kFree) << r.summary.estimator.warning;
  const EstimatorReport& e = r.summary.estimator;
  const evaluation::PoseErrorSample& f = r.summary.accuracy.final_pose;
  std::printf(
      "corner_dwell free, %.1f s: x %.2f ± %.2f mm, y %.2f ± %.2f mm, yaw %.3f ± %.3f "
      "deg; "
      "contacts %d used, %d unused\n",
      f.t_s, f.error_W.x() * 1e3, f.std_W.x() * 1e3, f.error_W.y() * 1e3,
      f.std_W.y() * 1e3, f.yaw_error_rad * 180 / M_PI, f.yaw_std_rad * 180 / M_PI,
      e.contact_factors, e.contacts_unused);
  // The walls x = 1 m (normal −x, d = −1 m) and y = 1.2 m (normal −y,
  // d = −1.2 m), each by its normal: within 2 mrad and 1 mm (measured at
  // most 0.7 mrad and 0.4 mm on seeds 1-3, the fit's offset σ 0.1 mm; before,
  // up to 12 mrad and 7.9 mm).
  ASSERT_EQ(e.free_walls.size(), 2u);
  int found = 0;
  for (const estimation::StartWall& w : e.free_walls) {
    std::printf("  wall n (%.5f, %.5f) d %.5f m, %d contacts, offset σ %.3f mm\n",
                w.n_W.x(), w.n_W.y(), w.d_m, w.contacts, w.offset_std_m * 1e3);
    const bool first = std::abs(w.n_W.x()) > std::abs(w.n_W.y());
    const Eigen::Vector3d n_true =
        first ? -Eigen::Vector3d::UnitX() : -Eigen::Vector3d::UnitY();
    const double d_true = first ? -1.0 : -1.2;
    found |= first ? 1 : 2;
    EXPECT_LT(std::acos(std::min(1.0, w.n_W.dot(n_true))), 2e-3) << d_true;
    EXPECT_LT(std::abs(w.d_m - d_true), 1e-3) << d_true;
  }
  EXPECT_EQ(found, 3);
  EXPECT_GT(f.t_s, 175.0);
  EXPECT_LT(e.contacts_unused, 0.01 * (e.contact_factors + e.contacts_unused));
  // Both horizontal coordinates within 3σ of the estimator's own σ and within
  // the 1 cm, at the end and at each minute of the dwell; the pose
  // NEES (6 dof, mean 6 if consistent, over the whole log) below 15.
  std::vector<evaluation::PoseErrorSample> samples = r.summary.accuracy.pose_series;
  samples.push_back(f);
  for (const evaluation::PoseErrorSample& p : samples) {
    if (p.t_s < 100.0) continue;  // the start and the transit to the corner
    for (int a = 0; a < 2; ++a) {
      EXPECT_LT(std::abs(p.error_W[a]), 3.0 * p.std_W[a]) << p.t_s << " s, axis " << a;
      EXPECT_LT(std::abs(p.error_W[a]), 10e-3) << p.t_s << " s, axis " << a;
    }
    EXPECT_LT(std::abs(p.yaw_error_rad), 3.0 * p.yaw_std_rad) << p.t_s << " s";
  }
  EXPECT_LT(r.summary.accuracy.pose_nees_mean, 15.0);
}

}  // namespace
}  // namespace feeler::pipeline
