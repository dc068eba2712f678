// Offline contact localisation over a whole log: the motion capture is
// smoothed around each haptic sample (PoseBuffer), the ContactEstimator runs
// sample by sample, and each detected tap is then refined with the samples
// around it, which an online estimator cannot see:
//  - taps shorter than min_tap_frames are dropped as noise;
//  - the tap's moment–angle line Γ = α + β θ (β = −3EI/a, SYSTEM.md §6) gives
//    the contact distance a: a < shaft_distance_ratio · L flags a shaft
//    contact, localised at a along the rod;
//  - the frames just before the onset and after the release whose motor angle
//    lies past the line's touch angle θ₀ = −α/β, and whose moment agrees with
//    the line, are contact frames too (the first millimetres of a tap are
//    below the detection threshold);
//  - the wall normal is the direction of the contact force summed over the
//    whole tap.
//
// The body's angular rate comes from the gyro when the log has one (PushImu):
// the free-rod model is driven by the base's rate and angular acceleration,
// and the smoothed motion capture's rate (a quadratic over ±half_window)
// rounds off a yaw-rate step, which a rod dragged through water answers
// within a frame or two. The gyro's bias (its random walk, SYSTEM.md §3) is
// not removed: at ≈ 1e-3 rad/s it changes the drag on the rod by far less
// than the moment noise.
//
// Memory is bounded by the longest tap (capped), not by the log. Frames come
// out in stamp order through the callback, each with its final decision.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/contact/contact_estimator.h"
#include "feeler/contact/contact_types.h"
#include "feeler/contact/pose_buffer.h"
#include "feeler/sensors/haptic_decoder.h"

namespace feeler::contact {

/// One haptic frame's final result.
struct FrameResult {
  int64_t stamp_ns = 0;
  int64_t sample_time_ns = 0;  ///< The true sampling instant (stamp − latency − offset).
  bool pose_valid = false;
  bool in_contact = false;
  ContactPoint point;  ///< Valid when in_contact and pose_valid.
  RodSample rod;
  PoseEstimate pose;  ///< The smoothed pose at the frame's instant (if pose_valid).
  double theta = 0.0, theta_dot = 0.0;
  double gamma = 0.0, gamma_free = 0.0, residual_sigma = 0.0;
  /// The contact filter's FT moment zero b, its rate and their covariance
  /// at this frame (ContactState::ft_bias, ft_bias_rate, ft_bias_cov).
  double ft_bias = 0.0, ft_bias_rate = 0.0;
  Eigen::Matrix2d ft_bias_cov = Eigen::Matrix2d::Zero();
  double rov_speed_m_s = 0.0;
};

struct LocaliserCounts {
  int64_t frames = 0;
  int64_t contact_frames = 0;
  int64_t taps = 0;          ///< Taps kept.
  int64_t dropped_taps = 0;  ///< Shorter than min_tap_frames.
  int64_t shaft_taps = 0;
  int64_t refined_frames = 0;  ///< Added at tap boundaries by the line test.
  int64_t pose_unusable = 0;   ///< Frames without a pose (gap, before/after mocap).
  int64_t pose_gap = 0;        ///< ... of which in a motion-capture gap.
  int64_t mocap_outliers = 0;  ///< Motion-capture rows dropped by the outlier gate.
  GateCounts gates;            ///< The contact filter's plausibility gates.
};

/// The release frame m (the first free one) among candidate frames 0 … n−1
/// by maximum likelihood. The wall only pushes: frames before m, held on the
/// wall, need a push p_k ≥ 0, and frames from m on would need it to pull
/// (p_k < 0); with the estimate p̂_k ~ N(p_k, σ_k²),
/// ln L(m) = Σ_{k<m} ln Φ(p̂_k/σ_k) + Σ_{k≥m} ln Φ(−p̂_k/σ_k). A frame whose
/// push exceeds 3 σ is held, and every frame before it: m lies after the
/// last such frame. A frame with a non-finite push or σ carries no
/// information (both states equally likely). Returns m in [0, n]; the first
/// of equally likely frames.
size_t ReleaseByLikelihood(const std::vector<double>& push,
                           const std::vector<double>& sigma);

class LogLocaliser {
 public:
  using FrameCallback = std::function<void(const FrameResult&)>;
  /// The body pose at a true instant from another estimator (a smoother over
  /// the whole log), in place of the smoothed motion capture: false when it
  /// has none at that instant.
  using PoseSource = std::function<bool(int64_t t_ns, PoseEstimate* pose)>;
  LogLocaliser(const config::SystemConfig& config, FrameCallback on_frame);
  /// With `pose_source` (may be empty: the motion capture), PushMocap is
  /// ignored and every frame is processed as it comes, its pose from the source.
  LogLocaliser(const config::SystemConfig& config, FrameCallback on_frame,
               PoseSource pose_source);
  ~LogLocaliser();

  /// Streams, each in stamp order; any interleaving.
  void PushMocap(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
                 const Eigen::Quaterniond& q_WM);
  void PushHaptic(const sensors::HapticSample& sample);
  /// A gyro sample (rad/s, in B, at its true instant): from the first one on,
  /// each frame's angular rate is the gyro's, interpolated at the frame's
  /// instant and rotated into W (the frame waits for the gyro sample after
  /// its instant, unless the gyro stream has stopped).
  void PushGyro(int64_t stamp_ns, const Eigen::Vector3d& w_B);
  /// End of the log: everything pending comes out.
  void Finish();

  /// False when the poses carry no base velocity (the mocap-free pass: the
  /// body frame, the base at rest). The free-rod push then holds the drag of
  /// the base's own motion, a bias its σ does not cover, and a tap's release
  /// is the first frame whose push crosses zero (trimmed while ≤ 0, extended
  /// while above off_sigma σ) instead of the maximum-likelihood frame, which
  /// takes the push as unbiased. True by default.
  void SetBaseVelocityKnown(bool known) { base_velocity_known_ = known; }

  const LocaliserCounts& counts() const { return counts_; }

 private:
  struct Record {
    sensors::HapticSample sample;
    ContactState state;
    PoseEstimate pose;
    bool has_pose = false;
    bool contact = false;  // final decision
  };
  void Drain(bool final);
  void Process(const sensors::HapticSample& sample);
  void OnRecord(Record&& rec);
  void FinalizeTap(size_t end);
  void Emit(size_t count);
  // The gyro's rate at t (in B), interpolated between the samples around it;
  // false when they are missing or further apart than kMaxGyroGap.
  bool GyroAt(int64_t t_ns, Eigen::Vector3d* w_B) const;

  config::SystemConfig config_;
  FrameCallback on_frame_;
  PoseSource pose_source_;
  PoseBuffer poses_;
  ContactEstimator estimator_;
  std::deque<sensors::HapticSample> pending_;
  struct GyroSample {
    int64_t t_ns;
    Eigen::Vector3d w_B;
  };
  std::deque<GyroSample> gyro_;  // since just before the oldest pending frame
  bool base_velocity_known_ = true;
  bool gyro_active_ = false;  // a gyro sample has come
  std::deque<Record> window_;
  // The open tap in window_: [tap_begin_, tap_end_) once released.
  bool tap_open_ = false;
  bool tap_released_ = false;
  size_t tap_begin_ = 0, tap_end_ = 0;
  int next_tap_ = 0;
  LocaliserCounts counts_;
};

}  // namespace feeler::contact
