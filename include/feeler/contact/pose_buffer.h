// The ROV pose at any instant from the motion-capture stream (SYSTEM.md §2).
//
// Each mocap sample is moved to its true time (stamp − latency) and to the
// body frame (X_WB = X_WM · X_BM⁻¹, X_BM the configured lever arm). A query
// at time t fits, over the samples within ±half_window of t, a quadratic in
// time to the position and to the attitude (as a rotation vector relative to
// the sample nearest t), weighted equally: a local Savitzky–Golay smoother on
// SE(3). Its output covariance is the fit's, σ² e₀ᵀ(AᵀA)⁻¹e₀, from the
// configured mocap noise — white noise in, the exact posterior of the fit
// out. With half_window = 0 it interpolates (SLERP, linear position) between
// the two samples around t instead.
//
// A query whose neighbouring samples are more than max_gap apart (an
// occlusion) is refused (kGap): no pose is invented across a long gap. The
// buffer holds a bounded number of samples (allocated once); Push() drops the
// oldest. Neither Push nor Query allocates or throws.
//
// Outlier gate: a sample is checked against the constant-velocity
// extrapolation of the two samples before it. The ROV cannot accelerate by more
// than max_accel (its thrust over its mass with added mass, SYSTEM.md §3), so
// the extrapolation holds to ½·a·Δt·(Δt + Δt₀) plus the mocap noise carried
// through it (outlier_sigmas · σ · √(1 + (1+τ)² + τ²), τ = Δt/Δt₀); likewise
// the attitude with max_angular_accel. A sample beyond is dropped and counted
// (outliers()). After kReseedAfter consecutive drops the stream is taken to have
// really jumped (a re-referenced motion capture): the sample is accepted and
// the gate starts again from it.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "feeler/config/system_config.h"

namespace feeler::contact {

/// A pose estimate with its uncertainty and rates.
struct PoseEstimate {
  Eigen::Quaterniond q_WB = Eigen::Quaterniond::Identity();
  Eigen::Vector3d p_WB = Eigen::Vector3d::Zero();
  /// Covariance of the position (m², W) and of the attitude error δ in
  /// R_WB · Exp(δ) (rad², B).
  Eigen::Matrix3d cov_p = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d cov_rot = Eigen::Matrix3d::Zero();
  Eigen::Vector3d v_WB = Eigen::Vector3d::Zero();  ///< Linear velocity, W (m/s).
  Eigen::Vector3d w_WB = Eigen::Vector3d::Zero();  ///< Angular velocity, W (rad/s).
  /// The pose fell in a gap shorter than max_gap and was bridged.
  bool bridged_gap = false;

  Eigen::Isometry3d X_WB() const;
  double yaw() const;
};

class PoseBuffer {
 public:
  enum class Status {
    kOk,
    kNotYet,  ///< t is later than the newest sample (plus half a window).
    kTooOld,  ///< t is before the oldest sample kept.
    kGap,     ///< t lies in a gap longer than max_gap.
    kTooFew,  ///< Fewer than 2 samples in the window.
  };

  struct Options {
    double latency_s = 0.0065;
    Eigen::Vector3d p_BM = Eigen::Vector3d::Zero();
    double max_gap_s = 0.05;
    double half_window_s = 0.15;  ///< 0: interpolate between two samples.
    double noise_std_m = 0.001;
    double noise_std_rad = 0.002;
    double rate_hz = 100.0;  ///< Nominal rate: longer steps count as bridged gaps.
    int capacity = 512;
    /// Outlier gate (0 sigmas: off): sensors.mocap.outlier_sigmas,
    /// max_accel_m_s2, max_angular_accel_rad_s2 (their defaults).
    double outlier_sigmas = 6.0;
    double max_accel_m_s2 = 10.0;
    double max_angular_accel_rad_s2 = 150.0;

    static Options FromConfig(const config::SystemConfig& config);
  };

  explicit PoseBuffer(const Options& options);

  /// Adds a mocap sample (stamp as logged, pose of M in W). Samples must come
  /// in increasing stamp order; an older or equal stamp is ignored (false), and
  /// so is a sample the outlier gate drops (false, counted in outliers()).
  bool Push(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
            const Eigen::Quaterniond& q_WM);

  /// The body pose at true time t_ns.
  Status Query(int64_t t_ns, PoseEstimate* out) const;

  /// True time of the newest sample (stamp − latency); INT64_MIN if empty.
  int64_t newest_ns() const;
  int64_t oldest_ns() const;
  /// True when a query at t_ns cannot change any more with later samples.
  bool Settled(int64_t t_ns) const;
  size_t size() const { return count_; }
  const Options& options() const { return options_; }
  void Clear() { count_ = 0; }
  /// Samples dropped by the outlier gate.
  int64_t outliers() const { return outliers_; }
  /// Consecutive drops after which the gate accepts the stream's new level.
  static constexpr int kReseedAfter = 3;

 private:
  struct Sample {
    int64_t t_ns;
    Eigen::Vector3d p;
    Eigen::Quaterniond q;
  };
  // i < count_ ≤ ring_.size() and head_ < ring_.size(): one wrap at most
  // (a subtraction, not a division: the smoother's window reads ~60 a frame).
  const Sample& at(size_t i) const {
    const size_t j = head_ + i;
    return ring_[j >= ring_.size() ? j - ring_.size() : j];
  }
  // Index of the first sample with t > t_ns (binary search), in [0, count_].
  size_t UpperBound(int64_t t_ns) const;

  Options options_;
  Eigen::Isometry3d X_MB_;
  std::vector<Sample> ring_;
  size_t head_ = 0, count_ = 0;
  int64_t outliers_ = 0;
  int consecutive_outliers_ = 0;
  int since_reseed_ = 2;  ///< Accepted samples since the last re-seed (gate needs 2).
};

const char* ToString(PoseBuffer::Status status);

}  // namespace feeler::contact
