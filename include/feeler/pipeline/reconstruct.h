// `feeler reconstruct`: a log → contacts, trajectory, fused map, surface,
// OctoMap, summary and report (issue "Offline reconstruction").
//
// Streams the log once: haptic frames are decoded and localised
// (pipeline::LocaliseLog), every frame's rod geometry carves free space and
// every contact is fused into the mapping::WallMap; memory is bounded by the
// map. Poses come from the smoothed motion capture. With an evaluator
// (evaluation::ReconstructionEvaluator, for simulated logs) each result is also
// handed to it and its accuracy goes into summary.json; the reconstruction
// itself never reads ground truth.
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>

#include "feeler/config/system_config.h"
#include "feeler/evaluation/reconstruction_evaluation.h"
#include "feeler/io/log_source.h"
#include "feeler/pipeline/localise_log.h"

namespace feeler::pipeline {

struct ReconstructOptions {
  std::string log_dir;  ///< A log directory or a .bag file.
  io::BagTopics topics;
  std::string output_dir;
  config::SystemConfig config;
  /// Optional: receives every frame and the map (not owned).
  evaluation::ReconstructionEvaluator* evaluator = nullptr;
  bool write_report = true;  ///< report.html through scripts/report.py.
  std::function<void(double)> progress;
};

struct ReconstructSummary {
  LocaliseLogSummary localise;
  int64_t contacts = 0;
  int64_t taps = 0;
  double processing_seconds = 0.0;
  double log_seconds = 0.0;
  bool evaluated = false;  ///< An evaluator was given: `accuracy` is filled.
  evaluation::ReconstructionAccuracy accuracy;
  std::string report_note;  ///< Why no report was written, if none was.
  std::string error;

  std::string BriefReport() const;
};

/// False with summary->error when the log cannot be read or the output not
/// written; corrupt records are counted in the summary, never fatal.
bool Reconstruct(const ReconstructOptions& options, ReconstructSummary* summary);

}  // namespace feeler::pipeline
