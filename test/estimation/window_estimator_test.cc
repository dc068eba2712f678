#include "feeler/estimation/window_estimator.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "../common/numeric_csv.h"
#include "feeler/common/so3.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/estimation/factor_check.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

// From src/estimation/marginalization.h (src-private: it carries Ceres'
// headers), exported by the library.
namespace feeler::estimation::internal {
bool TrailingMarginalCovariance(const Eigen::MatrixXd& H, int trailing, int chain_block,
                                Eigen::MatrixXd* X);
bool TrailingMarginalCovarianceDense(const Eigen::MatrixXd& H, int trailing,
                                     Eigen::MatrixXd* X);
}  // namespace feeler::estimation::internal

namespace feeler::estimation {
namespace {
namespace fs = std::filesystem;

// ---------------------------------------------------------------- prior

KeyframeState SomeState() {
  KeyframeState s;
  s.q_WB = Eigen::Quaterniond(
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -1, 0.4).normalized()));
  s.p_WB = Eigen::Vector3d(0.3, -1.2, -0.6);
  s.v_WB = Eigen::Vector3d(0.1, -0.05, 0.02);
  s.bias.gyro_rad_s = Eigen::Vector3d(0.003, -0.002, 0.004);
  s.bias.accel_m_s2 = Eigen::Vector3d(0.05, -0.03, 0.02);
  return s;
}

// The state moved by a rotation of 0.3 rad and centimetres: far enough from
// x0 that J_l⁻¹(φ) differs from I by ~5 %.
KeyframeState Moved(const KeyframeState& s) {
  KeyframeState x = s;
  x.q_WB = Eigen::Quaterniond(
               common::so3::ExpMatrix<double>(Eigen::Vector3d(0.2, -0.15, 0.16))) *
           s.q_WB;
  x.p_WB += Eigen::Vector3d(0.02, -0.01, 0.03);
  x.v_WB += Eigen::Vector3d(-0.01, 0.02, 0.005);
  x.bias.gyro_rad_s += Eigen::Vector3d(1e-3, -2e-3, 5e-4);
  x.bias.accel_m_s2 += Eigen::Vector3d(0.01, 0.02, -0.01);
  return x;
}

// A random symmetric positive-definite 15 × 15 system with the spread of
// eigenvalues of a keyframe's (1 to 1e6), and a gradient.
void RandomSystem(Eigen::Matrix<double, 15, 15>* H, Eigen::Matrix<double, 15, 1>* b) {
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Matrix<double, 15, 15> A;
  for (int r = 0; r < 15; ++r)
    for (int c = 0; c < 15; ++c) A(r, c) = n(rng);
  const Eigen::HouseholderQR<Eigen::Matrix<double, 15, 15>> qr(A);
  const Eigen::Matrix<double, 15, 15> Q = qr.householderQ();
  Eigen::Matrix<double, 15, 1> lambda;
  for (int k = 0; k < 15; ++k) lambda[k] = std::pow(10.0, 6.0 * k / 14.0);
  *H = Q * lambda.asDiagonal() * Q.transpose();
  for (int k = 0; k < 15; ++k) (*b)[k] = 10.0 * n(rng);
}

// x ⊟ x0 in the prior's coordinates: (½ Log(q q0⁻¹), δp, δv, δb).
Eigen::Matrix<double, 15, 1> Minus(const KeyframeState& x, const KeyframeState& x0) {
  Eigen::Matrix<double, 15, 1> d;
  d.head<3>() = 0.5 * common::so3::Log<double>(x.q_WB * x0.q_WB.conjugate());
  d.segment<3>(3) = x.p_WB - x0.p_WB;
  d.segment<3>(6) = x.v_WB - x0.v_WB;
  d.segment<3>(9) = x.bias.gyro_rad_s - x0.bias.gyro_rad_s;
  d.segment<3>(12) = x.bias.accel_m_s2 - x0.bias.accel_m_s2;
  return d;
}

// Central differences with a relative step of 1e-6 on a residual that is
// linear in x ⊟ x0 (and smooth in q through Log): accurate to ~1e-9 relative
// to the largest Jacobian entry (√1e6 = 1e3); 1e-6 leaves margin.
TEST(MarginalizationPrior,
     JacobiansMatchNumericDifferencesAwayFromTheLinearisationPoint) {
  Eigen::Matrix<double, 15, 15> H;
  Eigen::Matrix<double, 15, 1> b;
  RandomSystem(&H, &b);
  const KeyframeState x0 = SomeState();
  const JacobianCheck c = CheckMarginalizationPrior(x0, H, b, Moved(x0), 1e-6);
  EXPECT_TRUE(c.ok) << c.error_log;
  EXPECT_LT(c.max_relative_error, 1e-6);
  // At x0 itself too (φ = 0 branch of Log).
  const JacobianCheck c0 = CheckMarginalizationPrior(x0, H, b, x0, 1e-6);
  EXPECT_TRUE(c0.ok) << c0.error_log;
}

// ‖r(x)‖² − ‖r(x0)‖² = δᵀ H δ + 2 bᵀ δ with δ = x ⊟ x0 exactly (S ᵀS = H and
// Sᵀ r0 = b when H is full rank): the prior is the quadratic it was made
// from. Relative tolerance 1e-9 on terms of ~1e3: the eigen-decomposition's
// rounding (κ = 1e6 times 1e-16) is far below.
TEST(MarginalizationPrior, ReproducesTheQuadraticItWasMadeFrom) {
  Eigen::Matrix<double, 15, 15> H;
  Eigen::Matrix<double, 15, 1> b;
  RandomSystem(&H, &b);
  const KeyframeState x0 = SomeState();
  const KeyframeState x = Moved(x0);
  const Eigen::VectorXd r0 = CheckMarginalizationPrior(x0, H, b, x0, 1e-6).residual;
  const Eigen::VectorXd r = CheckMarginalizationPrior(x0, H, b, x, 1e-6).residual;
  ASSERT_EQ(r.size(), 15);
  const Eigen::Matrix<double, 15, 1> d = Minus(x, x0);
  const double expected = d.dot(H * d) + 2.0 * b.dot(d);
  const double got = r.squaredNorm() - r0.squaredNorm();
  EXPECT_NEAR(got, expected, 1e-9 * (std::abs(expected) + r0.squaredNorm()));
  // And the residual is not trivially zero.
  EXPECT_GT(std::abs(expected), 1.0);
}

// A keyframe's information in the mocap-free window: the gyro bias known to
// ~3e-6 rad/s (1e11), the position along a wall bound only by the motion
// prior (σ ≈ 1 m, 1), the rest between, with correlations. The smallest
// eigenvalue is ~1e-11 of the largest, a direction the system does determine;
// cut relative to H's own largest eigenvalue (1e-9) the prior dropped it, so
// the along-wall σ read 10⁵–10⁶ mm or the covariance failed. The cut on the
// Jacobi-scaled system keeps it: all 15 rows, and the quadratic reproduced
// (relative 1e-6: κ ≈ 1e11 times 1e-16 rounding, with margin).
TEST(MarginalizationPrior, KeepsAWeakDirectionBesideAStrongOneInOtherUnits) {
  Eigen::Matrix<double, 15, 15> C;
  Eigen::Matrix<double, 15, 1> b;
  RandomSystem(&C, &b);
  // C: a correlation-like matrix, eigenvalues 1…1e6, scaled to 1 on the diagonal.
  const Eigen::Matrix<double, 15, 1> c = C.diagonal().cwiseSqrt().cwiseInverse();
  C = c.asDiagonal() * C * c.asDiagonal();
  Eigen::Matrix<double, 15, 1> info;
  info << 1e8, 1e8, 1e8, 1e6, 1.0, 1e6, 1e4, 1e2, 1e4, 1e11, 1e11, 1e11, 1e6, 1e6, 1e6;
  const Eigen::Matrix<double, 15, 1> s = info.cwiseSqrt();
  const Eigen::Matrix<double, 15, 15> H = s.asDiagonal() * C * s.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 15, 15>> eig(H);
  ASSERT_LT(eig.eigenvalues().minCoeff(), 1e-9 * eig.eigenvalues().maxCoeff());
  b = s.asDiagonal() * b;
  const KeyframeState x0 = SomeState();
  const KeyframeState x = Moved(x0);
  const Eigen::VectorXd r0 = CheckMarginalizationPrior(x0, H, b, x0, 1e-6).residual;
  const Eigen::VectorXd r = CheckMarginalizationPrior(x0, H, b, x, 1e-6).residual;
  ASSERT_EQ(r.size(), 15);
  const Eigen::Matrix<double, 15, 1> d = Minus(x, x0);
  const double expected = d.dot(H * d) + 2.0 * b.dot(d);
  EXPECT_NEAR(r.squaredNorm() - r0.squaredNorm(), expected,
              1e-6 * (std::abs(expected) + r0.squaredNorm()));
}

// A patch's prior (n on the unit sphere, d), probed 0.2 rad and 5 mm away
// from its linearisation point: the sphere's Minus Jacobian there comes from
// central differences (step 1e-6, error ~1e-12 relative); bound as the
// keyframe prior's.
TEST(MarginalizationPrior, PatchPriorJacobiansMatchNumericDifferences) {
  Eigen::Matrix3d A;
  A << 3, 0.5, -0.2, 0.5, 2, 0.3, -0.2, 0.3, 1;
  const Eigen::Matrix3d H = A * A.transpose() * 1e4;
  const Eigen::Vector3d b(10, -5, 2);
  const Eigen::Vector3d n0 = Eigen::Vector3d(1, 0.2, -0.1).normalized();
  const Eigen::Vector3d n =
      (Eigen::AngleAxisd(0.2, Eigen::Vector3d(0.3, -1, 0.5).normalized()) * n0)
          .normalized();
  const JacobianCheck c = CheckPatchMarginalizationPrior(n0, 0.4, H, b, n, 0.405, 1e-6);
  EXPECT_TRUE(c.ok) << c.error_log;
  EXPECT_LT(c.max_relative_error, 1e-6);
  EXPECT_EQ(c.residual.size(), 3);
}

// ---------------------------------------------------------------- a short problem

// A constant-rate turn with a climb and a sway (as in factors_test), sampled
// by a noisy IMU at 100 Hz, a noisy motion capture at 100 Hz with latency and
// a depth sensor at 20 Hz.
struct Motion {
  Eigen::Vector3d w_B{0.1, -0.05, 0.3};
  Eigen::Matrix3d R0 = Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -1, 0.4).normalized())
                           .toRotationMatrix();
  Eigen::Matrix3d R(double t) const {
    return R0 * common::so3::ExpMatrix<double>(w_B * t);
  }
  Eigen::Vector3d p(double t) const {
    return Eigen::Vector3d(0.2 * std::sin(t), 0.02 * t * t, -0.5 - 0.05 * t);
  }
  Eigen::Vector3d a(double t) const {
    return Eigen::Vector3d(-0.2 * std::sin(t), 0.04, 0.0);
  }
};

constexpr double kLatency_s = 0.0065;

SmootherInput ShortProblem(double duration_s, const ImuNoise& noise) {
  const Motion m;
  ImuBias bias;
  bias.gyro_rad_s = Eigen::Vector3d(0.003, -0.002, 0.004);
  bias.accel_m_s2 = Eigen::Vector3d(0.05, -0.03, 0.02);
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0.0, 1.0);
  auto noise3 = [&](double s) {
    return Eigen::Vector3d(s * n(rng), s * n(rng), s * n(rng));
  };
  SmootherInput in;
  const double dt = 0.01;
  for (int k = 0; k * dt <= duration_s + 1e-9; ++k) {
    const double t = k * dt;
    ImuSample s;
    s.stamp_ns = k * 10'000'000LL;
    s.w_B_rad_s =
        m.w_B + bias.gyro_rad_s + noise3(noise.gyro_density_rad_s_sqrt_s / std::sqrt(dt));
    s.f_B_m_s2 = m.R(t).transpose() * (m.a(t) - GravityInW()) + bias.accel_m_s2 +
                 noise3(noise.accel_density_m_s2_sqrt_s / std::sqrt(dt));
    in.imu.push_back(s);
  }
  // Motion capture at true instants 3 ms + 10 ms k, stamped latency later.
  for (int k = 0; 0.003 + k * dt <= duration_s; ++k) {
    const double t = 0.003 + k * dt;
    MocapSample s;
    s.stamp_ns = std::llround((t + kLatency_s) * 1e9);
    s.q_WM = Eigen::Quaterniond(m.R(t) * common::so3::ExpMatrix<double>(noise3(0.002)));
    s.p_WM = m.p(t) + noise3(0.001);  // p_BM = 0
    in.mocap.push_back(s);
  }
  for (int k = 0; 0.001 + k * 0.05 <= duration_s; ++k) {
    const double t = 0.001 + k * 0.05;
    DepthSample d;
    d.stamp_ns = std::llround(t * 1e9);
    d.depth_m = -m.p(t).z() + 0.003873 * n(rng);
    in.depth.push_back(d);
  }
  return in;
}

// Pushes the streams merged by stamp (IMU first on ties), solving whenever a
// keyframe is due, and once at the end. Calls `before_solve` before each
// solve that a keyframe made due and `after_solve` after every solve.
template <typename B, typename F>
void Replay(const SmootherInput& in, WindowEstimator* estimator, B before_solve,
            F after_solve) {
  size_t i = 0, m = 0, d = 0;
  WindowEstimator::Summary summary;
  while (i < in.imu.size() || m < in.mocap.size() || d < in.depth.size()) {
    const int64_t ti = i < in.imu.size() ? in.imu[i].stamp_ns : INT64_MAX;
    const int64_t tm = m < in.mocap.size() ? in.mocap[m].stamp_ns : INT64_MAX;
    const int64_t td = d < in.depth.size() ? in.depth[d].stamp_ns : INT64_MAX;
    if (ti <= tm && ti <= td) {
      estimator->Push(in.imu[i++]);
    } else if (tm <= td) {
      estimator->Push(in.mocap[m++]);
    } else {
      estimator->Push(in.depth[d++]);
    }
    if (estimator->SolveDue()) {
      before_solve();
      EXPECT_TRUE(estimator->Solve(&summary)) << summary.message;
      after_solve(summary);
    }
  }
  EXPECT_TRUE(estimator->Solve(&summary)) << summary.message;
  after_solve(summary);
}

struct LastPoseGap {
  double position_m = 0, attitude_rad = 0, velocity_m_s = 0;
};

LastPoseGap CompareWithBatch(int window_keyframes, WindowEstimator::Summary* last) {
  const ImuNoise noise;
  const SmootherInput in = ShortProblem(4.0, noise);
  BatchSmoother::Options bo;
  bo.keyframe_interval_s = 0.1;
  bo.imu_noise = noise;
  bo.mocap_latency_s = kLatency_s;
  bo.compute_covariance = false;
  bo.function_tolerance = 1e-6;  // as the window's solves
  BatchSmoother batch(bo);
  BatchSmoother::Summary bs;
  EXPECT_TRUE(batch.Solve(in, &bs)) << bs.message;
  EXPECT_TRUE(bs.converged) << bs.message;

  WindowEstimator::Options wo;
  wo.window_keyframes = window_keyframes;
  wo.keyframe_interval_s = 0.1;
  wo.imu_noise = noise;
  wo.mocap_latency_s = kLatency_s;
  // The batch has no priors: none here either, so that the problems match.
  wo.initial_velocity_std_m_s = 0;
  // Converged solves: the comparison is of the estimators, not of the caps.
  wo.max_iterations = 50;
  wo.max_solve_time_s = 10.0;
  wo.compute_covariance = false;
  WindowEstimator window(wo);
  Replay(
      in, &window, [] {}, [&](const WindowEstimator::Summary& s) { *last = s; });

  const KeyframeState& b = batch.keyframes().back().state;
  const KeyframeState w = window.keyframe(window.num_keyframes() - 1);
  EXPECT_EQ(w.stamp_ns, b.stamp_ns);
  EXPECT_EQ(window.statistics().keyframes, bs.keyframes);
  EXPECT_EQ(window.statistics().mocap_factors, bs.mocap_factors);
  EXPECT_EQ(window.statistics().depth_factors, bs.depth_factors);
  LastPoseGap gap;
  gap.position_m = (w.p_WB - b.p_WB).norm();
  gap.attitude_rad = common::so3::Log<double>(w.q_WB * b.q_WB.conjugate()).norm();
  gap.velocity_m_s = (w.v_WB - b.v_WB).norm();
  std::printf("window %d: last pose %.3g m, %.3g rad, %.3g m/s from the batch's; %s\n",
              window_keyframes, gap.position_m, gap.attitude_rad, gap.velocity_m_s,
              last->BriefReport().c_str());
  return gap;
}

// With a window longer than the log nothing is dropped and the final solve is
// the batch's problem; what differs is the preintegrations' linearisation
// bias (the window's estimate at the time, the batch's zero; second order in
// the bias, ~(δb_g Δt)²) and both solvers' stopping tolerance.
TEST(WindowEstimator, EqualsTheBatchSolutionWhenNothingIsDropped) {
  WindowEstimator::Summary last;
  const LastPoseGap gap = CompareWithBatch(1000, &last);
  EXPECT_EQ(last.keyframes, 40);  // 0.01 s to 3.91 s at 0.1 s
  EXPECT_FALSE(last.has_prior);
  // Measured 0.4 µm, 2.0 µrad, 4.2 µm/s (both solvers stop at a relative
  // cost change of 1e-6); bounds 5× that, ~1e-3 of the motion capture's
  // noise (1 mm, 2 mrad).
  EXPECT_LT(gap.position_m, 2e-6);
  EXPECT_LT(gap.attitude_rad, 1e-5);
  EXPECT_LT(gap.velocity_m_s, 2e-5);
}

// With 5 keyframes in the window, 36 of the 41 are folded into the prior.
// For a linear-Gaussian problem the filter's last state equals the
// smoother's exactly; here the difference is the first-estimate
// linearisation of the prior (frozen at each marginalized estimate).
TEST(WindowEstimator, MatchesTheBatchLastPoseWithAShortWindow) {
  WindowEstimator::Summary last;
  const LastPoseGap gap = CompareWithBatch(5, &last);
  EXPECT_EQ(last.keyframes, 5);
  EXPECT_TRUE(last.has_prior);
  // Measured 0.1 µm, 1.4 µrad, 0.9 µm/s: no larger than the solvers'
  // tolerance above. Bounds: 1 % of the motion capture's noise (1 mm,
  // 2 mrad).
  EXPECT_LT(gap.position_m, 1e-5);
  EXPECT_LT(gap.attitude_rad, 2e-5);
  EXPECT_LT(gap.velocity_m_s, 1e-4);
}

// ---------------------------------------------------------------- pool_wall

std::string Simulated(const std::string& name, const std::vector<std::string>& overrides,
                      config::SystemConfig* system) {
  const std::string path =
      std::string(FEELER_SOURCE_DIR) + "/data/scenarios/" + name + ".yaml";
  sim::Scenario scenario;
  std::string error;
  EXPECT_TRUE(sim::LoadScenario(path, overrides, &scenario, system, &error)) << error;
  const std::string dir = (fs::temp_directory_path() /
                           ("feeler_window_" + name + "_" + std::to_string(::getpid())))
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

// 25 s of pool_wall (seed 1), replayed at a 10 Hz keyframe rate with a
// 10-keyframe window (1 s), solves capped at 10 iterations. The time cap is
// lifted here so that the result does not depend on the machine's load.
TEST(WindowEstimator, TracksPoolWallWithAConsistentCovariance) {
  config::SystemConfig system;
  const std::string dir = Simulated("pool_wall", {"seed=1", "duration_s=25"}, &system);
  SmootherInput in;
  std::string error;
  ASSERT_TRUE(ReadSmootherInput(dir, &in, &error)) << error;
  std::vector<TruthPose> truth;
  for (const auto& r : testing::ReadNumericCsv(dir + "/truth/pose.csv"))
    truth.push_back({std::llround(r[0]),
                     Eigen::Quaterniond(r[7], r[4], r[5], r[6]).normalized(),
                     Eigen::Vector3d(r[1], r[2], r[3])});
  fs::remove_all(dir);
  ASSERT_GT(truth.size(), 1000u);

  WindowEstimator::Options o = WindowEstimator::Options::FromConfig(system);
  o.max_solve_time_s = 1.0;
  WindowEstimator estimator(o);
  // After 2 s of warm-up (the first keyframe starts at rest velocity and
  // zero bias).
  const int64_t warm_up_ns = in.imu.front().stamp_ns + 2'000'000'000LL;
  int nees_n = 0, nees_within = 0, capped = 0, solves = 0;
  double nees_sum = 0, latest_sq = 0, lag_sq = 0;
  int latest_n = 0;
  std::vector<double> solve_ms;
  std::vector<KeyframeState> lagged;  // the oldest keyframe of each window
  // Before each solve: the new keyframe, predicted by the IMU over 0.1 s from
  // the last solved one, with its covariance propagated.
  int predicted_n = 0, predicted_within = 0;
  auto before_solve = [&] {
    Eigen::Isometry3d X;
    Eigen::Matrix<double, 6, 6> cov;
    int64_t t_ns = 0;
    Eigen::Quaterniond q;
    Eigen::Vector3d p;
    if (!estimator.LatestPose(&X, &cov, &t_ns) || t_ns < warm_up_ns ||
        !TruthAt(truth, t_ns, &q, &p))
      return;
    Eigen::Matrix<double, 6, 1> e;
    e << common::so3::Log<double>(q * Eigen::Quaterniond(X.linear()).conjugate()),
        p - X.translation();
    ++predicted_n;
    if (e.dot(cov.ldlt().solve(e)) <= 12.592) ++predicted_within;
  };
  Replay(in, &estimator, before_solve, [&](const WindowEstimator::Summary& s) {
    ++solves;
    if (s.hit_cap) ++capped;
    solve_ms.push_back(1e3 * s.total_time_s);
    Eigen::Isometry3d X;
    Eigen::Matrix<double, 6, 6> cov;
    int64_t t_ns = 0;
    ASSERT_TRUE(estimator.LatestPose(&X, &cov, &t_ns));
    if (estimator.num_keyframes() == o.window_keyframes)
      lagged.push_back(estimator.keyframe(0));
    Eigen::Quaterniond q;
    Eigen::Vector3d p;
    if (t_ns < warm_up_ns || !TruthAt(truth, t_ns, &q, &p)) return;
    const Eigen::Quaterniond q_hat(X.linear());
    Eigen::Matrix<double, 6, 1> e;
    e << common::so3::Log<double>(q * q_hat.conjugate()), p - X.translation();
    latest_sq += e.tail<3>().squaredNorm();
    ++latest_n;
    if (!s.covariance_ok) return;
    const double nees = e.dot(cov.ldlt().solve(e));
    nees_sum += nees;
    ++nees_n;
    if (nees <= 12.592) ++nees_within;  // χ²₆ 95 % quantile
  });
  int lag_n = 0;
  for (const KeyframeState& k : lagged) {
    Eigen::Quaterniond q;
    Eigen::Vector3d p;
    if (k.stamp_ns < warm_up_ns || !TruthAt(truth, k.stamp_ns, &q, &p)) continue;
    lag_sq += (k.p_WB - p).squaredNorm();
    ++lag_n;
  }
  std::sort(solve_ms.begin(), solve_ms.end());
  const double latest_rms_m = std::sqrt(latest_sq / std::max(1, latest_n));
  const double lag_rms_m = std::sqrt(lag_sq / std::max(1, lag_n));
  const double within = double(nees_within) / std::max(1, nees_n);
  std::printf(
      "pool_wall 25 s: %d solves (%d capped), solve median %.2f ms, max %.2f ms\n"
      "latest pose at each keyframe: position RMS %.3f mm (%d), NEES mean %.2f, within "
      "chi2_6 95%%: %.1f %% (%d)\n"
      "keyframes after 1 s in the window: position RMS %.3f mm (%d)\n"
      "new keyframes before their solve: within chi2_6 95%%: %.1f %% (%d)\n",
      solves, capped, solve_ms[solve_ms.size() / 2], solve_ms.back(), 1e3 * latest_rms_m,
      latest_n, nees_sum / std::max(1, nees_n), 100 * within, nees_n, 1e3 * lag_rms_m,
      lag_n, 100.0 * predicted_within / std::max(1, predicted_n), predicted_n);
  EXPECT_GT(latest_n, 200);  // 23 s at 10 Hz
  EXPECT_EQ(nees_n, latest_n);
  EXPECT_EQ(estimator.statistics().mocap_rejected, 0);
  // Measured: the latest pose (no motion capture yet for its last 6.5 ms)
  // 0.44 mm; the keyframes 1 s old 0.20 mm (the batch: 0.22 mm over 70 s);
  // NEES mean 5.42, 95.7 % within the χ²₆ 95 % bound. Bounds: 0.55 and
  // 0.30 mm (25 % and 50 % margin), ≥ 90 % (the figure) and a mean
  // within 25 % of 6 (errors correlated in time, as in the batch's test).
  EXPECT_LT(latest_rms_m, 0.55e-3);
  EXPECT_LT(lag_rms_m, 0.30e-3);
  EXPECT_GE(within, 0.90);
  EXPECT_NEAR(nees_sum / std::max(1, nees_n), 6.0, 1.5);
  // The new keyframe before its solve (IMU-predicted over 0.1 s, covariance
  // propagated): 95.2 % within; bound ≥ 90 %.
  EXPECT_GT(predicted_n, 200);
  EXPECT_GE(double(predicted_within) / std::max(1, predicted_n), 0.90);
}

TEST(WindowEstimator, SolveWithoutAKeyframeFailsWithAMessage) {
  WindowEstimator estimator((WindowEstimator::Options()));
  ImuSample s;
  estimator.Push(s);
  EXPECT_FALSE(estimator.SolveDue());
  WindowEstimator::Summary summary;
  EXPECT_FALSE(estimator.Solve(&summary));
  EXPECT_NE(summary.message.find("no keyframe"), std::string::npos) << summary.message;
  Eigen::Isometry3d X;
  EXPECT_FALSE(estimator.LatestPose(&X, nullptr));
  // Out-of-order and non-finite samples are counted, not used.
  estimator.Push(s);
  ImuSample bad;
  bad.stamp_ns = 10;
  bad.w_B_rad_s.x() = NAN;
  estimator.Push(bad);
  EXPECT_EQ(estimator.statistics().imu_rejected, 2);
}

TEST(WindowEstimator, OptionsNameTheFieldOutOfRange) {
  WindowEstimator::Options o;
  std::string error;
  EXPECT_TRUE(o.IsValid(&error)) << error;
  o.window_keyframes = 1;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("window_keyframes"), std::string::npos);
  o = WindowEstimator::Options();
  o.max_solve_time_s = 0;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("max_solve_time_s"), std::string::npos);
}

// ---------------------------------------------------------------- covariance

// A window-like H = JᵀJ: `k` chain blocks of 15 (unary rows on each, rows
// linking neighbours), then `m` trailing coordinates whose rows touch the
// chain's ends and, like patches, random chain blocks. Columns are scaled by
// 10^[−1.5, 1.5] (the units' spread of a keyframe's tangent). With
// `far_link`, one row also links chain blocks 0 and 2.
Eigen::MatrixXd ChainSystem(int k, int m, bool far_link, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  std::uniform_int_distribution<int> pick(0, k - 1);
  const int nu = 15 * k, size = nu + m;
  std::vector<Eigen::RowVectorXd> rows;
  auto add_rows = [&](int count, const std::vector<std::pair<int, int>>& ranges) {
    for (int r = 0; r < count; ++r) {
      Eigen::RowVectorXd row = Eigen::RowVectorXd::Zero(size);
      for (const auto& [o, len] : ranges)
        for (int c = o; c < o + len; ++c) row[c] = n(rng);
      rows.push_back(row);
    }
  };
  for (int i = 0; i < k; ++i) {
    add_rows(6, {{15 * i, 15}});
    if (i + 1 < k) add_rows(15, {{15 * i, 30}});
  }
  add_rows(15, {{nu, 15}, {0, 15}});                   // oldest to the chain
  add_rows(15, {{size - 15, 15}, {nu - 15, 15}});      // newest to the chain
  for (int p = nu + 15; p + 3 <= size - 15; p += 3) {  // patches
    add_rows(3, {{p, 3}, {15 * pick(rng), 15}});
    add_rows(3, {{p, 3}, {15 * pick(rng), 15}});
  }
  add_rows(m, {{nu, m}});  // the prior, the trailing block's own rows
  if (far_link) add_rows(1, {{0, 15}, {30, 15}});
  Eigen::MatrixXd J(rows.size(), size);
  for (size_t r = 0; r < rows.size(); ++r) J.row(r) = rows[r];
  Eigen::VectorXd scale(size);
  for (int c = 0; c < size; ++c) scale[c] = std::pow(10.0, u(rng));
  J = J * scale.asDiagonal();
  return J.transpose() * J;
}

// The block elimination of the chain equals the dense Cholesky on systems of
// the window's shape (8 keyframes between, oldest + 10 patches + newest).
// κ(H) ≈ 1e7 here; both are backward-stable Cholesky factorisations, so
// they differ by ~κ ε ≈ 1e-9 of the largest entry: 1e-7 relative bounds it
// with margin, far below the 0.2 % a NEES figure would notice.
TEST(TrailingMarginalCovariance, EqualsTheDenseCholeskyOnAChain) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    const int m = 15 + 30 + 15;
    const Eigen::MatrixXd H = ChainSystem(8, m, false, seed);
    Eigen::MatrixXd X, X_dense;
    ASSERT_TRUE(internal::TrailingMarginalCovariance(H, m, 15, &X));
    ASSERT_TRUE(internal::TrailingMarginalCovarianceDense(H, m, &X_dense));
    ASSERT_EQ(X.rows(), m);
    const double max = X_dense.cwiseAbs().maxCoeff();
    EXPECT_GT(max, 0.0);
    EXPECT_LT((X - X_dense).cwiseAbs().maxCoeff(), 1e-7 * max) << "seed " << seed;
    // And it is the marginal covariance: the trailing block of H⁻¹.
    const Eigen::MatrixXd H_inv =
        H.llt().solve(Eigen::MatrixXd::Identity(H.rows(), H.cols()));
    EXPECT_LT((X - H_inv.bottomRightCorner(m, m)).cwiseAbs().maxCoeff(), 1e-7 * max);
  }
}

// Without the chain structure (a link over a neighbour), or with a trailing
// size that leaves no whole chain block, the dense path is taken: the result
// is the dense one exactly. With everything trailing (no chain block) the
// chain path runs with nothing to eliminate, S = H, and does the same
// operations as the dense one, so the result is again equal exactly.
TEST(TrailingMarginalCovariance, FallsBackToTheDenseCholeskyOffAChain) {
  const int m = 60;
  const Eigen::MatrixXd far = ChainSystem(5, m, true, 4);
  const Eigen::MatrixXd chain = ChainSystem(4, m, false, 5);
  const std::vector<std::pair<const Eigen::MatrixXd*, int>> cases = {
      {&far, m}, {&chain, static_cast<int>(chain.rows())}, {&chain, m + 7}};
  for (const auto& [H, trailing] : cases) {
    Eigen::MatrixXd X, X_dense;
    ASSERT_TRUE(internal::TrailingMarginalCovariance(*H, trailing, 15, &X));
    ASSERT_TRUE(internal::TrailingMarginalCovarianceDense(*H, trailing, &X_dense));
    ASSERT_EQ(X.rows(), trailing);
    EXPECT_EQ(X, X_dense) << "trailing " << trailing;
  }
}

// A singular chain block (a keyframe no row constrains in one direction)
// makes a pivot fail: false, as the dense Cholesky.
TEST(TrailingMarginalCovariance, FailsOnASingularChain) {
  const int m = 60;
  Eigen::MatrixXd H = ChainSystem(6, m, false, 6);
  const int c = 15 * 3 + 4;  // a coordinate of chain block 3
  H.row(c).setZero();
  H.col(c).setZero();
  Eigen::MatrixXd X;
  EXPECT_FALSE(internal::TrailingMarginalCovarianceDense(H, m, &X));
  EXPECT_FALSE(internal::TrailingMarginalCovariance(H, m, 15, &X));
}

}  // namespace
}  // namespace feeler::estimation
