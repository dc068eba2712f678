// `feeler decode`: a log directory's haptic frames → SI wrench and angles CSV.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/rejection_log.h"
#include "feeler/sensors/haptic_decoder.h"

namespace feeler::pipeline {

/// The config for a log: `config_path` if given, else the log's own
/// (log.yaml `config:`, inline or a file relative to the log), else the shipped
/// default; then `overrides` (key=value). False with a one-line error.
bool ResolveConfig(const io::LogInfo& info, const std::string& config_path,
                   const std::vector<std::string>& overrides,
                   config::SystemConfig* config, std::string* error);

struct DecodeLogOptions {
  std::string log_dir;
  /// Columns stamp_ns,fx,fy,fz,mx,my,mz,theta1,theta2,reset. May be empty when
  /// `sink` is set (no file is written then).
  std::string output_csv;
  /// Optional: called with every decoded sample, in order (with or without a CSV).
  std::function<void(const sensors::HapticSample&)> sink;
  config::SystemConfig config;
  /// Called now and then with the fraction of haptic.csv read (0…1).
  std::function<void(double)> progress;
};

struct DecodeLogSummary {
  int64_t frames_read = 0;  ///< Data rows of haptic.csv, valid or not.
  int64_t decoded = 0;      ///< Written to the output.
  int64_t rejected = 0;
  int64_t resets = 0;  ///< Frames with the reset flag (decoded, counted).
  io::RejectionLog rejections;
  std::string error;  ///< Set when the run failed (no output worth using).

  /// Several lines: counts, rejections by reason, the first located examples.
  std::string BriefReport() const;
};

/// Decodes every frame of `haptic.csv` to the CSV and/or the sink. Returns false
/// (with summary->error) for a missing/unreadable directory or file, an
/// unwritable output, neither an output nor a sink, or no valid frame. Rejected
/// rows never stop the run.
bool DecodeLog(const DecodeLogOptions& options, DecodeLogSummary* summary);

}  // namespace feeler::pipeline
