// Contact localisation over a log directory: haptic.csv is decoded, merged in
// stamp order with mocap.csv and run through contact::LogLocaliser. Streaming:
// memory is bounded by the longest tap, not by the log.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "feeler/config/system_config.h"
#include "feeler/contact/log_localiser.h"
#include "feeler/io/rejection_log.h"

namespace feeler::pipeline {

struct LocaliseLogOptions {
  std::string log_dir;
  config::SystemConfig config;
  contact::LogLocaliser::FrameCallback on_frame;
  std::function<void(double)> progress;  ///< Fraction of haptic.csv read.
};

struct LocaliseLogSummary {
  int64_t frames_read = 0;  ///< Data rows of haptic.csv, valid or not.
  int64_t decoded = 0;
  int64_t rejected = 0;    ///< Rows of any stream rejected (by reason below).
  int64_t mocap_rows = 0;  ///< Valid motion-capture rows.
  io::RejectionLog rejections;
  contact::LocaliserCounts counts;
  double log_seconds = 0.0;  ///< Span of the haptic stamps.
  double processing_seconds = 0.0;
  std::string error;
};

/// False with summary->error for a missing directory or haptic.csv, a missing
/// mocap.csv (no pose, no contact point), or no valid haptic frame.
bool LocaliseLog(const LocaliseLogOptions& options, LocaliseLogSummary* summary);

}  // namespace feeler::pipeline
