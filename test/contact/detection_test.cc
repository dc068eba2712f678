// Contact detection on the two moments the sensor reads in the sweep's
// normal plane, Mz and My (SYSTEM.md §6, a wall tilted out of the vertical
// bends the rod out of the sweep plane: Mz = Γ cos φ, My = −Γ sin φ), and the
// tap boundaries at fast and damped sweeps, with latency and on other walls,
// against the simulator's ground truth (fixed seeds).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "../common/scenario_run.h"
#include "common/numeric_csv.h"
#include "common/reconstruct_run.h"
#include "common/temp_dir.h"
#include "common/truth.h"
#include "feeler/config/system_config.h"
#include "feeler/contact/contact_estimator.h"
#include "feeler/contact/log_localiser.h"
#include "feeler/model/motor.h"
#include "feeler/model/rod_dynamics.h"
#include "feeler/sensors/haptic_decoder.h"

namespace feeler::contact {
namespace {

struct Detection {
  double precision = 0, recall = 0, contact_rms_m = 0, map_rms_m = 0;
};

// `reconstruct` of `log` (its config with `overrides`) against its truth.
Detection Reconstructed(const std::string& log, const std::vector<std::string>& overrides,
                        const std::string& label) {
  Detection r;
  testing::TempDir out("detection_out");
  const testing::ReconstructRun run =
      testing::ReconstructEvaluated(log, out.str(), overrides);
  EXPECT_TRUE(run.ok) << run.error;
  const auto& a = run.summary.accuracy;
  r.precision = a.contacts.precision;
  r.recall = a.contacts.recall;
  r.contact_rms_m = a.contacts.error.rms;
  r.map_rms_m = a.map.rms_m;
  std::printf("%s: precision %.4f, recall %.4f, contact RMS %.3f mm, map RMS %.3f mm\n",
              label.c_str(), r.precision, r.recall, r.contact_rms_m * 1e3,
              r.map_rms_m * 1e3);
  return r;
}

// A sample at rest (θ fixed) with moments Mz, My (N·m).
sensors::HapticSample AtRest(int k, double mz, double my) {
  sensors::HapticSample s;
  s.stamp_ns = static_cast<int64_t>(k * 1e9 / 77.0);
  s.theta1 = -0.8;
  s.wrench_A[4] = my;
  s.wrench_A[5] = mz;
  return s;
}

TEST(ContactDetection, TheOutOfPlaneMomentCountsAtTheOnsetAndItsZeroIsTracked) {
  config::SystemConfig c;  // moment noise 1 mN·m on Mz and My
  ContactEstimator estimator(c);
  PoseEstimate pose;
  pose.cov_p = Eigen::Matrix3d::Identity() * 1e-6;
  pose.cov_rot = Eigen::Matrix3d::Identity() * 4e-6;
  // 10 s free at rest while My's zero drifts by 0.3 mN·m/s (the FT zero's
  // drift, SYSTEM.md §10): no contact, and the zero is followed.
  int k = 0;
  bool any_contact = false;
  for (; k < 770; ++k) {
    const double my = 3e-4 * k / 77.0;
    any_contact |= estimator.Update(AtRest(k, 0.0, my), pose).in_contact;
  }
  EXPECT_FALSE(any_contact);
  // The zero's filter lags a ramp by its rate's settling: within 0.3 mN·m
  // (0.3 σ) of the 3 mN·m reached.
  EXPECT_NEAR(estimator.state().ft_bias_y, 3e-4 * (k - 1) / 77.0, 3e-4);
  // A wall tilted by q = 1.5 (56°) pushing 7.2 mN·m: Mz = 4 mN·m (4 σ, below
  // on_sigma = 5 alone), My = −6 mN·m on top of the zero. Chi-square 16 + 36
  // = 52 > 28.7 (the 2-dof quantile of 5 σ): a contact, on its first frame.
  const double zero_y = 3e-4 * k / 77.0;
  const ContactState& s = estimator.Update(AtRest(k, 4e-3, zero_y - 6e-3), pose);
  EXPECT_TRUE(s.onset);
  EXPECT_NEAR(s.moment_y, -6e-3, 3e-4);
  // Mz alone is below the 1-dof threshold: the test on Mz would miss it.
  EXPECT_LT(std::abs(s.gamma - s.gamma_free), c.contact.on_sigma * s.residual_sigma);
}

TEST(ContactDetection, TiltedFacetsOfARoughWallAreDetectedOnMzAndMy) {
  // mesh_wall's facets tilt up to ~35° out of the vertical: part of the bend
  // goes out of the sweep plane (My), and a test on Mz alone found the taps
  // late. Measured with the test on Mz alone: recall 0.845 / 0.813 / 0.831,
  // precision 0.948 / 0.946 / 0.969 (seeds 1–3); on (Mz, My) with the touch
  // line of the physical slope: recall 0.938 / 0.946 / 0.946, precision
  // 0.972 / 0.961 / 0.976. The recall bound lies 3.8 points below the lowest
  // after and 5.5 above the highest before.
  for (int seed = 1; seed <= 3; ++seed) {
    const testing::ScenarioRun& run =
        testing::Simulated("mesh_wall", {"seed=" + std::to_string(seed)});
    ASSERT_TRUE(run.ok) << run.error;
    const Detection r =
        Reconstructed(run.dir, {}, "mesh_wall seed " + std::to_string(seed));
    EXPECT_GE(r.recall, 0.90) << "seed " << seed;
    EXPECT_GE(r.precision, 0.94) << "seed " << seed;
  }
}

// Per frame of `reconstruct` of `log` (its config with `overrides`): the
// detector's contact and the truth's at the frame's stamp, with precision and
// recall.
struct FrameDetection {
  Detection d;
  std::vector<bool> detected, truth;
};
FrameDetection DetectedFrames(const std::string& log,
                              const std::vector<std::string>& overrides,
                              const std::string& label) {
  FrameDetection f;
  testing::TempDir out("detection_frames");
  const testing::ReconstructRun run =
      testing::ReconstructEvaluated(log, out.str(), overrides);
  EXPECT_TRUE(run.ok) << run.error;
  f.d.precision = run.summary.accuracy.contacts.precision;
  f.d.recall = run.summary.accuracy.contacts.recall;
  std::map<int64_t, bool> truth;
  for (const testing::TruthAntennaRow& r : testing::ReadTruthAntenna(log))
    truth[r.stamp_ns] = r.antenna.contact;
  // frames.csv: stamp_ns, theta, gamma, gamma_free, sigma, contact, ...
  for (const auto& row : testing::ReadNumericCsv(out.str() + "/frames.csv")) {
    if (row.size() < 6) continue;
    const auto it = truth.find(static_cast<int64_t>(row[0]));
    f.detected.push_back(row[5] == 1.0);
    f.truth.push_back(it != truth.end() && it->second);
  }
  std::printf("%s: precision %.4f, recall %.4f\n", label.c_str(), f.d.precision,
              f.d.recall);
  return f;
}

// Detected runs of contact frames with no true contact frame in them or on
// either side.
int RunsWithoutContact(const FrameDetection& f) {
  int count = 0;
  const size_t n = f.detected.size();
  for (size_t i = 0; i < n;) {
    if (!f.detected[i]) {
      ++i;
      continue;
    }
    size_t j = i;
    while (j < n && f.detected[j]) ++j;
    bool touched = false;
    for (size_t k = i > 0 ? i - 1 : 0; k < std::min(n, j + 1); ++k) touched |= f.truth[k];
    if (!touched) {
      std::printf("  detected frames %zu–%zu: no true contact in or next to them\n", i,
                  j - 1);
      ++count;
    }
    i = j;
  }
  return count;
}

TEST(ContactDetection, ARodKickedBetweenTwoFramesIsNotTakenForAHeldTap) {
  // mesh_wall, 30 s: at the first waypoint's turn (t ≈ 26 s on every seed)
  // the tip strikes a facet and leaves it within one 13 ms frame interval; no
  // frame's stamp finds it on the wall, and the freed rod rings 13–19σ off
  // the no-wall run, its moment rising and falling while the base turns away
  // from the wall. Without the held-line test (contact.held_line_test) the
  // detector takes it for a 5–6-frame tap on every seed: precision
  // 0.881 / 0.877 / 0.922, one such run per seed. With it, a tap is kept only
  // when its first frames from the touch on follow a held tip's line in
  // θ + yaw (the contact's slope, or any slope ≤ 0) at the 0.999 χ²
  // quantile: seeds 1 and 2 (χ² 29.5 and 72.7 against 18.7 and 20.7 for the
  // contact's line, 22.0 and 67.2 against 16.5 and 18.7 for the best slope
  // ≤ 0) are dropped, precision 0.952 / 0.966. Seed 3's kicked rod (Γ 2.8,
  // 4.3, 7.3, 5.7, 3.3 mN·m over 5 frames) has a least-squares slope of
  // +0.04 N·m/rad: the constrained fit is the flat line, χ² 13.6 against
  // 18.7 on 4 degrees of freedom (p ≈ 0.01), and 5 frames cannot reject it
  // at 0.999: it stays (precision 0.922 either way). Recall 0.868 / 0.864 /
  // 0.894 either way. Bounds: seeds 1 and 2 no such run and precision 0.94
  // (a frame of 62 above the measured 0.952 and 5 points above the 0.88
  // without the test); seed 3 at most its one run and precision 0.91 (one
  // frame of 64 below the measured); recall 0.85 (2 frames of 66 below the
  // lowest).
  for (int seed = 1; seed <= 3; ++seed) {
    const testing::ScenarioRun& run = testing::Simulated(
        "mesh_wall", {"seed=" + std::to_string(seed), "duration_s=30"});
    ASSERT_TRUE(run.ok) << run.error;
    const FrameDetection f =
        DetectedFrames(run.dir, {"contact.held_line_test=true"},
                       "mesh_wall 30 s seed " + std::to_string(seed));
    const int orphans = RunsWithoutContact(f);
    if (seed < 3) {
      EXPECT_EQ(orphans, 0) << "seed " << seed;
      EXPECT_GE(f.d.precision, 0.94) << "seed " << seed;
    } else {
      EXPECT_LE(orphans, 1) << "seed " << seed;
      EXPECT_GE(f.d.precision, 0.91) << "seed " << seed;
    }
    EXPECT_GE(f.d.recall, 0.85) << "seed " << seed;
  }
}

TEST(ContactDetection, AFaintTapOfATurningVehicleIsKeptByTheHeldLineTest) {
  // calib_yaw seed 1 (12 s): a faint tap at t ≈ 9.6 s, true contact on
  // frames 741–756, Γ ≤ 6 mN·m, while the vehicle's heading turns. The
  // onset's backward test extends it over 3 free frames before the touch
  // (Γ −1.8, −1.3, −0.9 mN·m, then 3.2, 2.2, 3.8): a held line through the
  // tap's first 6 frames from there fitted neither side and the first
  // version of the test dropped the whole tap (recall over the 80 s log
  // 0.991 → 0.980). From the touch on (the first frame above the release
  // threshold) the contact's line fits, χ² 14.8 against 20.7: the tap is
  // kept, its 16 true frames detected (frames 738–757) with the test on as
  // off; tested from the boundary-extended first frame instead, this
  // version's fits drop it too (0 of 16 found, recall 0.992 → 0.930). Bound:
  // 14 of the 16 (a frame at each end may move; a dropped tap gives none).
  const testing::ScenarioRun& run =
      testing::Simulated("calib_yaw", {"seed=1", "duration_s=12"});
  ASSERT_TRUE(run.ok) << run.error;
  const FrameDetection f =
      DetectedFrames(run.dir, {"contact.held_line_test=true"}, "calib_yaw 12 s seed 1");
  int true_frames = 0, found = 0;
  for (size_t i = 730; i < std::min<size_t>(770, f.truth.size()); ++i) {
    true_frames += f.truth[i];
    found += f.truth[i] && f.detected[i];
  }
  EXPECT_EQ(true_frames, 16);
  EXPECT_GE(found, 14);
}

struct BoundaryCase {
  const char* label;
  const char* scenario;
  int seed;
  double speed_rad_s;
  double damping_ratio;
  std::vector<std::string> extra;  // system-config keys, both sides
  double min_precision, min_recall;
};

// Each case's log simulated and reconstructed (pool_wall with its sweep
// speed and damping; `extra` on both sides) against the truth's contacts.
void CheckBoundaries(const std::vector<BoundaryCase>& cases) {
  for (const BoundaryCase& k : cases) {
    std::vector<std::string> sim = {"seed=" + std::to_string(k.seed)};
    std::vector<std::string> rec;
    if (std::string(k.scenario) == "pool_wall") {
      sim.push_back("motor.speed_rad_s=" + std::to_string(k.speed_rad_s));
      const std::string damping = "rod.damping_ratio=" + std::to_string(k.damping_ratio);
      sim.push_back("config." + damping);
      rec.push_back(damping);
    }
    for (const std::string& e : k.extra) {
      sim.push_back("config." + e);
      rec.push_back(e);
    }
    const testing::ScenarioRun& run = testing::Simulated(k.scenario, sim);
    ASSERT_TRUE(run.ok) << run.error;
    const Detection r = Reconstructed(run.dir, rec, k.label);
    EXPECT_GE(r.precision, k.min_precision) << k.label;
    EXPECT_GE(r.recall, k.min_recall) << k.label;
  }
}

TEST(ContactRelease, FastDampedLateAndOtherWallsKeepTheTapBoundaries) {
  // The tap boundaries against truth, before → after (the touch from the
  // moment–angle line of the physical slope through the tap's first frames,
  // decided by the posterior odds of contact; the release where the push on
  // the unloading line falls to zero):
  //  - 1 rad/s, seed 2: a tap has two or three loading frames, too few for a
  //    fitted line, and the onset frames were lost: recall 0.823 → 0.981,
  //    precision 0.971 → 0.972;
  //  - ζ 0.7 at 0.5 rad/s, seed 1: precision 0.967 → 0.991, recall 0.974 →
  //    0.990 (the release ran on while the line's push was within 1.25 σ of
  //    pulling);
  //  - the shipped sweep, seed 3: recall 0.973 → 0.987, precision 0.991 →
  //    0.993; the same with the FT stamped 30 ms and the mocap 20 ms late (and
  //    configured so): the same figures, the alignment removes known latency;
  //  - corner seed 2: recall 0.970 → 0.983; pillar seed 3: precision 0.957 →
  //    0.989.
  //  - ζ 0.7 at 1 rad/s, seed 2: the rod is already bent by its drag and
  //    damping (ψ ≈ 0.044 free) and most taps pass the onset test on their
  //    last frame only; a one-frame detection was dropped before the boundary
  //    tests could extend it: recall 0.765 → 0.994 (precision 0.925 → 0.907,
  //    one frame after most releases: see README);
  //  - ζ 0.7 at 0.2 rad/s with 0.4 mN·m of moment noise, seed 1 (the
  //    quasi-static release of a damped rod): the push's damping term with
  //    the rate from the neighbouring frames' angles instead of the causal
  //    filter's, which lags where the sweep turns: recall 0.9755 → 0.9886,
  //    precision 0.9917 → 0.9886.
  // Each case failed its "before" on at least one bound.
  // The simulator's held rod then left the wall early (its rate lagged by
  // θ̈ dt / 2: src/sim/truth_rod.h); with that mended the true taps end
  // later, and the release takes the contact's own moment–angle line near
  // its end (log_localiser.cc). Before → after, the same seeds:
  //  - 1 rad/s, seed 2: 0.976 / 0.981 → 0.983 / 0.972; seed 1 (added):
  //    0.971 / 0.987 → 0.984 / 0.982, both at the 0.98;
  //  - ζ 0.7 at 1 rad/s, seed 2: 0.907 / 0.994 → 0.980 / 0.928: the damped
  //    rod's release now ends one frame early on 26 of 63 taps (the push
  //    there is within its noise of zero: the damping moment 2ζ c θ̇ / ω
  //    ≈ 19 mN·m against 18 mN·m of stiffness, θ̇ from the angles). A known
  //    shortfall against the 0.98 (README), not a target: the
  //    bounds sit below the measured 0.980 / 0.928 by about a frame in a
  //    hundred, so that a further loss fails.
  // The release frame by maximum likelihood over the candidate frames (the
  // frames held need the wall to push, those after it would need it to pull;
  // each frame's push with its noise) instead of the first frame whose push
  // crosses a threshold: a tap of a few frames (no unloading line) kept a
  // frame only while its push exceeded off_sigma σ. Before → after:
  //  - ζ 0.7 at 1 rad/s, seed 2: 0.980 / 0.928 → 0.979 / 0.973 (seed 1:
  //    32 of 63 taps ended a frame early, now 4; 4 end a frame late);
  //    seed 3 (added): 0.977 / 0.899 → 0.976 / 0.968;
  //  - 1 rad/s, seed 2: 0.983 / 0.972 → 0.983 / 0.974; the other cases
  //    here unchanged.
  const std::vector<BoundaryCase> cases = {
      {"damped, 1 rad/s", "pool_wall", 2, 1.0, 0.7, {}, 0.97, 0.963},
      {"damped, 1 rad/s, seed 3", "pool_wall", 3, 1.0, 0.7, {}, 0.968, 0.958},
      // The 0.98 (measured 0.9835 / 0.9817; with the FT zero's
      // start from the free rod's share of it, contact.model_ft_zero, off
      // by default, 0.9800 / 0.9835: two false frames more).
      {"1 rad/s, seed 1", "pool_wall", 1, 1.0, 0.01, {}, 0.98, 0.98},
      {"damped, 0.2 rad/s, 0.4 mN·m",
       "pool_wall",
       1,
       0.2,
       0.7,
       {"sensors.ft.noise_std=[0.005,0.005,0.01,0.0004,0.0004,0.0004]"},
       0.985,
       0.982},
      {"1 rad/s", "pool_wall", 2, 1.0, 0.01, {}, 0.98, 0.97},
      {"damped, 0.5 rad/s", "pool_wall", 1, 0.5, 0.7, {}, 0.98, 0.98},
      {"shipped", "pool_wall", 3, 0.5, 0.01, {}, 0.98, 0.98},
      {"latency",
       "pool_wall",
       3,
       0.5,
       0.01,
       {"sensors.ft.latency_s=0.03", "sensors.mocap.latency_s=0.02"},
       0.98,
       0.98},
      {"corner", "corner", 2, 0.5, 0.01, {}, 0.98, 0.975},
      {"pillar", "pillar", 3, 0.5, 0.01, {}, 0.975, 0.975},
  };
  CheckBoundaries(cases);
}

TEST(ContactRelease, SlowNoisyOnsetsAreFoundAndEverySweepNoiseAndDampingVariationHolds) {
  // The detector's onset lags the touch by the frames the moment takes to
  // climb to on_sigma σ: on_sigma σ / (c |θ̇| Δt) ≈ 5 · 2 mN·m / (0.55 N·m/rad
  // · 0.2 rad/s / 77 Hz) ≈ 7 frames at a 0.2 rad/s sweep with 2 mN·m of
  // moment noise, plus the noise's scatter. The boundary tests could look
  // back 6 frames only, and every tap lost its first frames (recall
  // 0.903 / 0.906 / 0.904, seeds 1–3); the window now holds 16 (24 gives
  // the same figures on every case below: the posterior-odds test, not the
  // window, ends the extension). Before → after:
  //  - 0.2 rad/s, 2 mN·m, seed 1: precision 0.997 → 0.991, recall 0.903 →
  //    0.979;
  //  - the same with ζ 0.7, seed 2: precision 0.988 → 0.983, recall 0.947 →
  //    0.977.
  // The other variations did not change (1 rad/s at ζ 0.3 and 2 mN·m still
  // miss the 0.98: README); their bounds sit below the measured
  // figure by about one frame per ten taps (0.005–0.009), so that a loss at
  // the boundaries fails:
  //  - ζ 0.3 at 0.5 rad/s, seed 1: 0.995 / 0.989; at 0.2 rad/s with
  //    0.4 mN·m: 0.994 / 0.994; at 1 rad/s: 0.953 / 0.953;
  //  - 1 rad/s with 0.4 mN·m, seed 1: 0.974 / 0.996; with 2 mN·m, seed 2:
  //    0.975 / 0.944;
  //  - the shipped sweep with 2 mN·m, seed 1: 0.988 / 0.971;
  //  - corrugated, seed 1: 0.978 / 0.969.
  // With the simulator's held rod mended and the release on the contact's
  // moment–angle line (FastDampedLateAndOtherWallsKeepTheTapBoundaries),
  // the same seeds, before → after:
  //  - 0.2 rad/s, 2 mN·m: 0.991 / 0.979 → 0.991 / 0.980; damped: 0.983 /
  //    0.977 → 0.990 / 0.977;
  //  - ζ 0.3 at 1 rad/s: 0.953 / 0.951 → 0.980 / 0.933 (the damped rod's
  //    releases a frame early, as at ζ 0.7);
  //  - 1 rad/s with 0.4 mN·m: 0.974 / 0.996 → 0.991 / 0.991; with 2 mN·m:
  //    0.975 / 0.946 → 0.985 / 0.943;
  //  - 2 mN·m: 0.987 / 0.971 → 0.987 / 0.973;
  //  - corrugated: 0.978 / 0.967 → 0.993 / 0.945 (the true taps on the
  //    ridges now end later too, and the detector's release does not
  //    follow them: the wall turns under the tip).
  // The release frame by maximum likelihood
  // (FastDampedLateAndOtherWallsKeepTheTapBoundaries), the same seeds,
  // before → after:
  //  - ζ 0.3 at 1 rad/s: 0.980 / 0.933 → 0.980 / 0.940;
  //  - 1 rad/s with 2 mN·m: 0.985 / 0.943 → 0.985 / 0.963; seed 1 (added):
  //    0.981 / 0.947 → 0.981 / 0.963;
  //  - corrugated: 0.993 / 0.945 → 0.989 / 0.945; the others unchanged.
  const std::string noise_low =
      "sensors.ft.noise_std=[0.005,0.005,0.01,0.0004,0.0004,0.0004]";
  const std::string noise_2x = "sensors.ft.noise_std=[0.01,0.01,0.02,0.002,0.002,0.002]";
  const std::vector<BoundaryCase> cases = {
      {"0.2 rad/s, 2 mN·m", "pool_wall", 1, 0.2, 0.01, {noise_2x}, 0.985, 0.98},
      {"0.2 rad/s, 2 mN·m, damped", "pool_wall", 2, 0.2, 0.7, {noise_2x}, 0.975, 0.97},
      {"ζ 0.3, 0.5 rad/s", "pool_wall", 1, 0.5, 0.3, {}, 0.988, 0.982},
      {"ζ 0.3, 0.2 rad/s, 0.4 mN·m", "pool_wall", 1, 0.2, 0.3, {noise_low}, 0.988, 0.988},
      {"ζ 0.3, 1 rad/s", "pool_wall", 1, 1.0, 0.3, {}, 0.975, 0.932},
      {"1 rad/s, 0.4 mN·m", "pool_wall", 1, 1.0, 0.01, {noise_low}, 0.985, 0.985},
      {"1 rad/s, 2 mN·m", "pool_wall", 2, 1.0, 0.01, {noise_2x}, 0.98, 0.955},
      {"1 rad/s, 2 mN·m, seed 1", "pool_wall", 1, 1.0, 0.01, {noise_2x}, 0.975, 0.955},
      {"2 mN·m", "pool_wall", 1, 0.5, 0.01, {noise_2x}, 0.98, 0.963},
      {"corrugated", "corrugated", 1, 0.5, 0.01, {}, 0.985, 0.94},
  };
  CheckBoundaries(cases);
}

// The free rod swept by the servo (SYSTEM.md §5, §6) as the simulator drives
// it: the servo's loop on a triangle reference at `speed` (rad/s) stepped at
// 1 ms, the rod driven by its angle's differences, frames at 77 Hz with the
// encoder's ticks and the FT's moment noise. Returns the rms of the estimator's
// free-rod model error Γ_true − Γ_free (mN·m) on the frames where the servo
// turns round (|θ̈| ≥ 2 rad/s²) and counts the frames taken for contact.
struct FreeSweep {
  double turn_rms_mNm = 0.0, steady_rms_mNm = 0.0;
  int contact_frames = 0;
};
FreeSweep SweepFreeRod(double speed, bool servo_drive) {
  config::SystemConfig c;
  ContactEstimator estimator(c);
  estimator.set_servo_drive(servo_drive);
  model::MotorModel motor(c.motor, c.model, 1e-3);
  model::RodDynamics rod(c.rod, c.tip, c.model, c.fluid_density());
  const Eigen::Vector3d p_BA(c.joint.offset_m, 0.0, c.joint.height_m);
  const double hi = 0.0, lo = -1.0, period = 2.0 * (hi - lo) / speed;
  motor.Reset(hi);
  const double tick = 2.0 * M_PI / c.motor.ticks_per_rev;
  std::mt19937 rng(7);
  std::normal_distribution<double> n01;
  double th_prev = hi, thd_prev = 0.0, next_frame = 0.0;
  double turn_ss = 0.0, steady_ss = 0.0;
  int turn_n = 0, steady_n = 0;
  FreeSweep out;
  for (int k = 1; k <= 40000; ++k) {
    const double t = 1e-3 * k;
    const double ph = std::fmod(t, period) / period;
    motor.Step(ph < 0.5 ? hi - 2.0 * ph * (hi - lo) : lo + (2.0 * ph - 1.0) * (hi - lo));
    const double th = motor.output_angle();
    const double thd = (th - th_prev) / 1e-3, thdd = (thd - thd_prev) / 1e-3;
    th_prev = th;
    thd_prev = thd;
    rod.Step(1e-3,
             model::MakeRodBaseMotion(0.0, Eigen::Vector3d::Zero(),
                                      Eigen::Vector3d::Zero(), p_BA, th, thd, thdd));
    if (t < next_frame) continue;
    next_frame += 1.0 / 77.0;
    sensors::HapticSample s;
    s.stamp_ns = static_cast<int64_t>(std::llround(t * 1e9));
    s.theta1 = tick * std::round(motor.theta() / tick);
    s.wrench_A[4] = c.sensors.ft.noise_std[4] * n01(rng);
    s.wrench_A[5] = rod.BaseMoment() + c.sensors.ft.noise_std[5] * n01(rng);
    const ContactState& st = estimator.UpdateWithoutPose(s);
    if (t < 2.0) continue;  // the filters settled
    out.contact_frames += st.in_contact;
    const double e = rod.BaseMoment() - st.ft_bias - st.gamma_free;
    if (std::abs(thdd) >= 2.0) {
      turn_ss += e * e;
      ++turn_n;
    } else {
      steady_ss += e * e;
      ++steady_n;
    }
  }
  out.turn_rms_mNm = 1e3 * std::sqrt(turn_ss / std::max(turn_n, 1));
  out.steady_rms_mNm = 1e3 * std::sqrt(steady_ss / std::max(steady_n, 1));
  std::printf(
      "free sweep %.1f rad/s, %s: model error rms %.2f mN·m at the turns "
      "(%d frames), %.2f steady (%d), %d frames taken for contact\n",
      speed, servo_drive ? "servo drive" : "held rates", out.turn_rms_mNm, turn_n,
      out.steady_rms_mNm, steady_n, out.contact_frames);
  return out;
}

TEST(FreeRodModel, TheServosTurnaroundIsPredictedWithinTheMomentNoise) {
  // The free rod's moment error Γ_true − Γ_free on the frames where the
  // servo turns round, with the constant-acceleration θ filter's rate and
  // acceleration held over each frame interval, and with the rod driven by
  // the servo's loop smoothed by the frame's angle (set_servo_drive). Seed 7,
  // 38 s, mN·m (turns / steady):
  //   0.2 rad/s: 0.73 / 0.52 → 0.53 / 0.45
  //   0.5 rad/s: 1.56 / 0.60 → 0.63 / 0.51
  //   1.0 rad/s: 2.68 / 0.70 → 0.78 / 0.40
  // The held rates lag the reversal's θ̈ (−30 rad/s² peak at 1 rad/s, over
  // 2–3 frames; I θ̈ ≈ 14 mN·m). With the loop the error at the turns is
  // within the moment noise σ = 1 mN·m: the bound (1 mN·m) holds it there
  // with a margin of 0.2 mN·m for the 45–356 frames' scatter (the rms of n
  // frames of the filter's own error, ≈ 0.5 mN·m, scatters by ≈ 0.5/√(2n),
  // under 0.06 mN·m); the held rates' error at 0.5 and 1 rad/s is above
  // 1.2 mN·m (1.56 and 2.68), so the bound fails without the drive.
  for (double speed : {0.2, 0.5, 1.0}) {
    const FreeSweep held = SweepFreeRod(speed, false);
    const FreeSweep r = SweepFreeRod(speed, true);
    EXPECT_EQ(r.contact_frames, 0) << speed;
    EXPECT_EQ(held.contact_frames, 0) << speed;
    EXPECT_LT(r.turn_rms_mNm, 1.0) << speed;
    // The steady sweep no worse than with the held rates (+0.05 mN·m: the
    // scatter of ~2600 frames' rms).
    EXPECT_LT(r.steady_rms_mNm, held.steady_rms_mNm + 0.05) << speed;
    if (speed >= 0.5) EXPECT_GT(held.turn_rms_mNm, 1.2) << speed;
  }
}

// ReleaseByLikelihood on synthetic pushes with a known release.
TEST(ReleaseByLikelihood, NoiseFreePushesGiveTheFirstFrameThatWouldNeedAPull) {
  const std::vector<double> one(8, 1.0);
  // Held while the push is positive, free from the first frame that would
  // need the wall to pull.
  EXPECT_EQ(ReleaseByLikelihood({5, 4, 3, 2, 1, -1, -2, -3}, one), 5u);
  EXPECT_EQ(ReleaseByLikelihood({-1, -2, -3}, {1, 1, 1}), 0u);  // none held
  EXPECT_EQ(ReleaseByLikelihood({1, 2, 0.5}, {1, 1, 1}), 3u);   // all held
  EXPECT_EQ(ReleaseByLikelihood({}, {}), 0u);
  // A push beyond 3 σ holds every frame before it (a tap is one interval),
  // although the frames before would rather pull.
  EXPECT_EQ(ReleaseByLikelihood({-1, -1, 4, -1, -1}, {1, 1, 1, 1, 1}), 3u);
  // Below 3 σ it is weighed: the two frames in front pulling by 2 σ win.
  EXPECT_EQ(ReleaseByLikelihood({-2, -2, 2.9, -1, -1}, {1, 1, 1, 1, 1}), 0u);
  // σ scales the evidence: a small push known well outweighs a larger one
  // known badly.
  EXPECT_EQ(ReleaseByLikelihood({2, 0.5, -1}, {1, 0.1, 10}), 2u);
  EXPECT_EQ(ReleaseByLikelihood({2, -0.5, 1}, {1, 0.1, 10}), 1u);
}

TEST(ReleaseByLikelihood, FramesWithoutAFinitePushOrSigmaCarryNoInformation) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  // The unknown frame between the last push and the first pull: both
  // releases around it are equally likely, and the earlier is returned.
  EXPECT_EQ(ReleaseByLikelihood({2, 1, nan, -1, -2}, {1, 1, 1, 1, 1}), 2u);
  EXPECT_EQ(ReleaseByLikelihood({2, 1, 5, -1, -2}, {1, 1, nan, 1, 1}), 2u);
  EXPECT_EQ(ReleaseByLikelihood({2, 1, inf, -1, -2}, {1, 1, 1, 1, 1}), 2u);
  // Elsewhere it changes nothing.
  EXPECT_EQ(ReleaseByLikelihood({2, nan, 1, -1, -2}, {1, 1, 1, 1, 1}), 3u);
  // σ = 0 (no noise configured) decides by the sign.
  EXPECT_EQ(ReleaseByLikelihood({1e-6, -1e-6}, {0, 0}), 1u);
  // Mismatched lengths: the common frames only.
  EXPECT_EQ(ReleaseByLikelihood({2, 1, -1, -2}, {1, 1}), 2u);
}

TEST(ReleaseByLikelihood, FarTailPushesKeepRankingTheReleases) {
  // ln Φ(x) underflowed below x ≈ −37 to a floor (ln 1e-300 = −690.8), so a
  // release that contradicted a frame by 40 σ cost no more than one that
  // contradicted it by 37 σ. Here one frame pulls by 40 σ (ln Φ(−40) =
  // −804.6) and the 120 after it push by 2.99 σ (each ln Φ(−2.99) = −6.575,
  // −789.0 in all): the wall is more likely never to have held it (m = 0)
  // than to have held all 121 frames; with the floor it was m = 121.
  std::vector<double> push(121, 2.99), sigma(121, 1.0);
  push[0] = -40.0;
  EXPECT_EQ(ReleaseByLikelihood(push, sigma), 0u);
  // 140 such frames (−920.5) outweigh the pull: held throughout.
  push.assign(141, 2.99);
  sigma.assign(141, 1.0);
  push[0] = -40.0;
  EXPECT_EQ(ReleaseByLikelihood(push, sigma), 141u);
}

TEST(ReleaseByLikelihood, NoisyUnloadingRampsAreReleasedAtTheTrueFrame) {
  // A quasi-static release: the push falls by Δ per frame through zero
  // between frames m − 1 and m (p_k = Δ (m − k − u), u ~ U(0, 1), the
  // release's phase within the frame), each push read with noise σ = 1.
  // The frames on either side of the release have |p| < Δ, so no rule finds
  // it every time; the likelihood should find the true frame most often and
  // be early as often as late. Measured over 4000 draws (fixed seed), Δ = 2σ:
  // exact 0.635, |error| ≤ 1 on 0.9955, mean error +0.007 frames. For
  // comparison (the same model, numpy): the first frame below zero, exact
  // 0.612, mean −0.04; the first below off_sigma = 2.5 σ (the detector's
  // own release), exact 0.083, mean −1.27. Bounds about 3 standard errors
  // below (exact: ±0.008 each; mean: ±0.01).
  std::mt19937 rng(19);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> phase(0.0, 1.0);
  constexpr int kDraws = 4000, kFrames = 16, kRelease = 8;
  constexpr double kSlope = 2.0;
  int exact = 0, within_one = 0;
  double sum_error = 0.0;
  for (int d = 0; d < kDraws; ++d) {
    const double u = phase(rng);
    std::vector<double> push(kFrames), sigma(kFrames, 1.0);
    for (int k = 0; k < kFrames; ++k) push[k] = kSlope * (kRelease - k - u) + noise(rng);
    const int m = static_cast<int>(ReleaseByLikelihood(push, sigma));
    exact += m == kRelease;
    within_one += std::abs(m - kRelease) <= 1;
    sum_error += m - kRelease;
  }
  std::printf("exact %.4f, within one %.4f, mean error %+.4f frames\n",
              double(exact) / kDraws, double(within_one) / kDraws, sum_error / kDraws);
  EXPECT_GE(double(exact) / kDraws, 0.61);
  EXPECT_GE(double(within_one) / kDraws, 0.99);
  EXPECT_LT(std::abs(sum_error / kDraws), 0.03);
}

}  // namespace
}  // namespace feeler::contact
