// `feeler identify`: bench identification of a log directory (tracker issue 8).
//
// Reads a bench log (LOG_FORMAT.md: `haptic.csv` and `motor_cmd.csv`), decodes
// the haptic stream (DecodeLog: zeroed wrench in A, motor angles), takes
// Γ = Mz in A and θ = motor 1 from each frame and θ* = (ticks1 − zero_ticks)·
// 2π/ticks_per_rev from each command, runs ident::Identify (identify.h: uniform
// grid, FFT and Welch FRFs, transfer-function fits, ARX) and writes
//   frf.csv, tf.yaml, summary.json  (ident::WriteIdentification)
//   report.md                       the figures, the trustworthy band, the input
//                                   damage and the warnings, with bode.png
//                                   (scripts/plot_bode.py) as its figure.
// Rejected rows of either file are counted by reason and located, never fatal.
#pragma once

#include <functional>
#include <string>

#include "feeler/config/system_config.h"
#include "feeler/ident/identify.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/rejection_log.h"
#include "feeler/pipeline/decode_log.h"

namespace feeler::pipeline {

struct MotorCmdSummary {
  int64_t commands = 0;  ///< Valid rows of motor_cmd.csv.
  io::RejectionLog rejections;
};

/// The streams of a bench log: haptic frames (decoded with `config`, stamps
/// moved back by config.sensors.ft.latency_s to the sampling instants) and
/// motor commands. False (with *error naming the file) for a missing or unreadable
/// file, no valid frame or no valid command. `decode` and `commands` receive
/// the counts and rejections either way.
bool ReadBenchStreams(const io::LogInfo& info, const config::SystemConfig& config,
                      ident::BenchStreams* streams, DecodeLogSummary* decode,
                      MotorCmdSummary* commands, std::string* error,
                      const std::function<void(double)>& progress = nullptr);

struct IdentifyLogOptions {
  std::string log_dir;
  std::string output_dir;
  config::SystemConfig config;
  ident::IdentifyOptions identify;
  /// Called with the fraction of haptic.csv read (0…1).
  std::function<void(double)> progress;
};

struct IdentifyLogSummary {
  io::LogInfo info;
  ident::IdentifyOptions options;  ///< As used.
  double latency_s = 0.0;          ///< Haptic latency taken off the frame stamps.
  DecodeLogSummary decode;
  MotorCmdSummary commands;
  ident::IdentifyResult result;
  std::vector<std::string> warnings;  ///< About the log (setup, medium, damage).
  std::string error;                  ///< Set when the run failed.

  /// Several lines: the input, the identification, the warnings.
  std::string BriefReport() const;
};

/// Reads, identifies and writes the output directory (see above). False with
/// summary->error on a missing log, unreadable files, a log that cannot be
/// identified (ident::Identify's reasons: no excitation, too short, …) or an
/// unwritable output.
bool IdentifyLog(const IdentifyLogOptions& options, IdentifyLogSummary* summary);

/// The Markdown report written as report.md (bode.png is referenced, not made).
std::string IdentificationReport(const IdentifyLogSummary& summary);

}  // namespace feeler::pipeline
