// Accuracy of a reconstruction against a simulated log's ground truth
// (LOG_FORMAT.md truth/): the contacts frame by frame (contact_evaluation.h),
// the trajectory against the true body pose, and the map against the true
// wall (map_metrics.h). The reconstruction never reads truth/; it hands its
// results to this evaluator when one is given.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "feeler/contact/log_localiser.h"
#include "feeler/evaluation/contact_evaluation.h"
#include "feeler/evaluation/map_metrics.h"
#include "feeler/mapping/wall_map.h"

namespace feeler::evaluation {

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
};

class ReconstructionEvaluator {
 public:
  /// The evaluator for `log` (a log directory, or a bag with its truth/
  /// beside it). Null when the log has no truth/; null with `*error` set when
  /// it has one that cannot be read.
  static std::unique_ptr<ReconstructionEvaluator> ForLog(const std::string& log,
                                                         double tip_radius_m,
                                                         std::string* error);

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

  // The truth is streamed (the frames come in stamp order): memory does not
  // grow with the log.
  std::string truth_dir_;
  std::unique_ptr<ContactEvaluator> contacts_;
  std::unique_ptr<PoseCursor> poses_;
  double nees_sum_ = 0.0, position_nees_sum_ = 0.0;
  int64_t nees_in_bounds_ = 0, nees_n_ = 0;
  double trajectory_ss_ = 0.0;
  int64_t trajectory_n_ = 0;
};

}  // namespace feeler::evaluation
