// Contact localisation over a log (a log directory or a ROS 1 bag, through
// io::OpenLog): the haptic frames are decoded, merged in stamp order with the
// motion capture and run through contact::LogLocaliser. Streaming: memory is
// bounded by the longest tap, not by the log.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/contact/log_localiser.h"
#include "feeler/io/log_source.h"
#include "feeler/io/rejection_log.h"

namespace feeler::pipeline {

struct LocaliseLogOptions {
  std::string log_dir;  ///< A log directory or a .bag file.
  io::BagTopics topics;
  config::SystemConfig config;
  contact::LogLocaliser::FrameCallback on_frame;
  /// Optional: the poses from another estimator instead of the smoothed
  /// motion capture (contact::LogLocaliser).
  contact::LogLocaliser::PoseSource pose_source;
  /// False when pose_source gives no base velocity (the mocap-free pass):
  /// contact::LogLocaliser::SetBaseVelocityKnown.
  bool base_velocity_known = true;
  std::function<void(double)> progress;  ///< Fraction of haptic.csv read.
};

struct LocaliseLogSummary {
  int64_t frames_read = 0;  ///< Data rows of haptic.csv, valid or not.
  int64_t decoded = 0;
  int64_t rejected = 0;    ///< Rows of any stream rejected (by reason below).
  int64_t mocap_rows = 0;  ///< Valid motion-capture rows.
  io::RejectionLog rejections;
  contact::LocaliserCounts counts;
  int64_t ft_spikes = 0;  ///< Frames dropped by the decoder's spike gate.
  /// Haptic frames missing from the stream, estimated from the gaps between
  /// consecutive stamps longer than 1.5 nominal periods (sensors.ft.rate_hz):
  /// round(gap / period) − 1 each.
  int64_t frames_missing = 0;
  int64_t resets = 0;    ///< Frames with the board's reset flag.
  int64_t rezeroes = 0;  ///< Zeros re-estimated after a reset (on_reset: rezero).
  /// Suspected gross clock offsets between streams (see
  /// sensors.max_stream_offset_s).
  std::vector<std::string> warnings;
  double log_seconds = 0.0;  ///< Span of the haptic stamps.
  double processing_seconds = 0.0;
  std::string error;
};

/// False with summary->error for a missing or unreadable log, a log without
/// any motion-capture pose (no contact could be placed), or no valid haptic
/// frame.
bool LocaliseLog(const LocaliseLogOptions& options, LocaliseLogSummary* summary);

}  // namespace feeler::pipeline
