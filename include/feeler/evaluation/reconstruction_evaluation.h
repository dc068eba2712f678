// Accuracy of a reconstruction against a simulated log's ground truth
// (LOG_FORMAT.md truth/): the contacts frame by frame (contact_evaluation.h),
// the trajectory against the true body pose, and the map against the true
// wall (map_metrics.h). The reconstruction never reads truth/; it hands its
// results to this evaluator when one is given.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "feeler/contact/log_localiser.h"
#include "feeler/evaluation/contact_evaluation.h"
#include "feeler/evaluation/map_metrics.h"
#include "feeler/geometry/wall.h"
#include "feeler/mapping/wall_map.h"

namespace feeler::evaluation {

/// One frame's pose against the true body pose, decomposed for a wall
/// (mocap-free figures): the position error p̂ − p_true in W with the
/// estimate's σ per axis, the yaw error with its σ, and along the true wall's
/// outward normal n at the point closest to the true body position and the
/// horizontal along-wall direction ẑ × n.
struct PoseErrorSample {
  double t_s = NAN;  ///< Since the first frame with a pose.
  Eigen::Vector3d error_W = Eigen::Vector3d::Constant(NAN);
  Eigen::Vector3d std_W = Eigen::Vector3d::Constant(NAN);
  double yaw_error_rad = NAN, yaw_std_rad = NAN;
  Eigen::Vector3d wall_normal_W = Eigen::Vector3d::Constant(NAN);
  double wall_normal_error_m = NAN, wall_normal_std_m = NAN;
  double along_wall_error_m = NAN, along_wall_std_m = NAN;
};

struct ReconstructionAccuracy {
  ContactEvaluation contacts;
  MapMetrics map;
  double trajectory_error_rms_m = NAN;  ///< Body position at the frames' instants.
  /// NEES of the frames' poses against the true body pose, over (δ, δp) with
  /// the frame's block-diagonal covariance (cov_rot, cov_p; 6 dof): the mean
  /// and the fraction within the two-sided 95 % bounds of χ²₆ [1.237, 14.45],
  /// over the frames with a positive-definite covariance (`nees_frames`).
  double pose_nees_mean = NAN;
  double pose_nees_in_95_bounds = NAN;
  double position_nees_mean = NAN;  ///< The position part alone (3 dof).
  int64_t nees_frames = 0;
  /// The last frame with a pose, and one sample every pose_series_interval_s
  /// (60 s) of the log before it.
  PoseErrorSample final_pose;
  std::vector<PoseErrorSample> pose_series;
  /// The map's wall-normal error late in the log: the signed distance to the
  /// true wall (truth/wall.yaml; + in the water) of the contacts of the last
  /// late_window_s (60 s) of frames: mean, RMS and count.
  double late_contact_offset_mean_m = NAN, late_contact_offset_rms_m = NAN;
  int64_t late_contacts = 0;
};

class ReconstructionEvaluator {
 public:
  /// The evaluator for `log` (a log directory, or a bag with its truth/
  /// beside it). Null when the log has no truth/; null with `*error` set when
  /// it has one that cannot be read.
  static std::unique_ptr<ReconstructionEvaluator> ForLog(const std::string& log,
                                                         double tip_radius_m,
                                                         std::string* error);

  /// Turns on the mocap-free figures: the frames' pose errors
  /// (ReconstructionAccuracy::final_pose, pose_series; NaN without this
  /// call), with their wall-normal and along-wall parts, and the late
  /// contacts' offsets, from truth/wall.yaml. False when the wall cannot be
  /// read (the pose errors are kept, their wall parts and the offsets stay
  /// NaN).
  bool EnableWallFigures(std::string* error);

  /// One frame's final result; returns its contact-point error (m), NaN
  /// unless the frame is a true contact found in contact with a pose.
  double AddFrame(const contact::FrameResult& frame);

  /// The map against the true wall, and the totals.
  bool Finish(const mapping::WallMap& map, ReconstructionAccuracy* out,
              std::string* error);
  /// As above, with the map's octree read only once `octree_ready()` has
  /// returned (evaluation::EvaluateMap).
  bool Finish(const mapping::WallMap& map, ReconstructionAccuracy* out,
              std::string* error, const std::function<void()>& octree_ready);

  ~ReconstructionEvaluator();

 private:
  // truth/pose.csv read alongside the frames: the two rows around the latest
  // frame's instant.
  struct PoseCursor;
  ReconstructionEvaluator(std::string truth_dir,
                          std::unique_ptr<ContactEvaluator> contacts,
                          std::unique_ptr<PoseCursor> poses);

  PoseErrorSample PoseError(const contact::FrameResult& f, const Eigen::Vector3d& p_true,
                            const Eigen::Quaterniond& q_true, int64_t t_ns) const;

  // The truth is streamed (the frames come in stamp order): memory does not
  // grow with the log.
  std::string truth_dir_;
  std::unique_ptr<ContactEvaluator> contacts_;
  std::unique_ptr<PoseCursor> poses_;
  // truth/wall.yaml's wall (null when it cannot be read): the wall-normal
  // figures.
  std::shared_ptr<const geometry::Wall> wall_;
  PoseErrorSample last_pose_;
  std::vector<PoseErrorSample> pose_series_;
  int64_t first_pose_ns_ = 0;
  bool any_pose_ = false;
  std::deque<std::pair<int64_t, double>> late_offsets_;  // (frame ns, distance)
  double nees_sum_ = 0.0, position_nees_sum_ = 0.0;
  int64_t nees_in_bounds_ = 0, nees_n_ = 0;
  double trajectory_ss_ = 0.0;
  int64_t trajectory_n_ = 0;
};

}  // namespace feeler::evaluation
