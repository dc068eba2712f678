// The pose buffer's outlier gate (pose_buffer.h): a motion-capture row that
// the ROV's acceleration cannot explain is dropped and counted; real motion
// and a persistent jump are kept.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "feeler/contact/pose_buffer.h"

namespace feeler::contact {
namespace {

PoseBuffer::Options GateOptions() {
  PoseBuffer::Options o;
  o.latency_s = 0.0;
  o.half_window_s = 0.15;
  o.noise_std_m = 0.001;
  o.noise_std_rad = 0.002;
  o.capacity = 2000;
  return o;
}

// A swaying, yawing path at 100 Hz with 1 mm / 2 mrad white noise.
struct Path {
  std::mt19937_64 rng{3};
  std::normal_distribution<double> n{0.0, 1.0};
  Eigen::Vector3d p(double t) const {
    return Eigen::Vector3d(0.3 * std::sin(1.5 * t), 0.08 * t, 0.1 * std::cos(t));
  }
  Eigen::Quaterniond q(double t) const {
    return Eigen::Quaterniond(
        Eigen::AngleAxisd(0.5 * std::sin(2.0 * t), Eigen::Vector3d::UnitZ()));
  }
  void Push(PoseBuffer* buf, int i, const Eigen::Vector3d& offset = {0, 0, 0}) {
    const double t = 0.01 * i;
    const Eigen::Vector3d noise(n(rng), n(rng), n(rng));
    const Eigen::Vector3d rot(n(rng), n(rng), n(rng));
    buf->Push(std::llround(t * 1e9), p(t) + 1e-3 * noise + offset,
              q(t) * Eigen::Quaterniond(
                         Eigen::AngleAxisd(2e-3 * rot.norm(), rot.normalized())));
  }
};

TEST(PoseGate, DropsAOneMetreOutlierRowAndCountsIt) {
  PoseBuffer buf(GateOptions());
  Path path;
  for (int i = 0; i < 1000; ++i)
    path.Push(&buf, i, i == 500 ? Eigen::Vector3d(1.0, 0, 0) : Eigen::Vector3d::Zero());
  EXPECT_EQ(buf.outliers(), 1);
  PoseEstimate pose;
  ASSERT_EQ(buf.Query(std::llround(5.0e9), &pose), PoseBuffer::Status::kOk);
  // Without the gate the 1 m row pulls the 31-sample quadratic fit by tens of
  // mm; with it the fit is within its noise (σ ≈ 0.3 mm; 2 mm is > 6σ).
  EXPECT_LT((pose.p_WB - path.p(5.0)).norm(), 2e-3);
}

TEST(PoseGate, KeepsNoisyMotionAtTheROVsAcceleration) {
  PoseBuffer buf(GateOptions());
  Path path;
  // 0.3 m sway at 1.5 rad/s: 0.68 m/s² peak, with 1 mm noise; 60 s of rows.
  for (int i = 0; i < 6000; ++i) path.Push(&buf, i);
  EXPECT_EQ(buf.outliers(), 0);
}

TEST(PoseGate, AcceptsAPersistentJumpAfterThreeRows) {
  PoseBuffer buf(GateOptions());
  Path path;
  for (int i = 0; i < 600; ++i)
    path.Push(&buf, i, i >= 300 ? Eigen::Vector3d(0, 0.5, 0) : Eigen::Vector3d::Zero());
  // The first kReseedAfter − 1 rows at the new level are dropped, then the
  // gate starts again from it.
  EXPECT_EQ(buf.outliers(), PoseBuffer::kReseedAfter - 1);
  PoseEstimate pose;
  ASSERT_EQ(buf.Query(std::llround(5.0e9), &pose), PoseBuffer::Status::kOk);
  EXPECT_LT((pose.p_WB - path.p(5.0) - Eigen::Vector3d(0, 0.5, 0)).norm(), 2e-3);
}

TEST(PoseGate, ZeroSigmasTurnTheGateOff) {
  PoseBuffer::Options o = GateOptions();
  o.outlier_sigmas = 0.0;
  PoseBuffer buf(o);
  Path path;
  for (int i = 0; i < 100; ++i)
    path.Push(&buf, i, i == 50 ? Eigen::Vector3d(1.0, 0, 0) : Eigen::Vector3d::Zero());
  EXPECT_EQ(buf.outliers(), 0);
}

}  // namespace
}  // namespace feeler::contact
