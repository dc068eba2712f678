// `feeler reconstruct`: a log → contacts, trajectory, fused map, surface,
// OctoMap, summary and report (issue "Offline reconstruction").
//
// Streams the log once: haptic frames are decoded and localised
// (pipeline::LocaliseLog), every frame's rod geometry carves free space and
// every contact is fused into the mapping::WallMap; memory is bounded by the
// map. Poses come from the smoothed motion capture. When the log has truth/
// the accuracy against it is added to summary.json (only the evaluation reads
// truth/).
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <string>

#include "feeler/config/system_config.h"
#include "feeler/contact/evaluation.h"
#include "feeler/io/log_source.h"
#include "feeler/mapping/map_metrics.h"
#include "feeler/pipeline/localise_log.h"

namespace feeler::pipeline {

struct ReconstructOptions {
  std::string log_dir;  ///< A log directory or a .bag file.
  io::BagTopics topics;
  std::string output_dir;
  config::SystemConfig config;
  bool evaluate = true;      ///< Use truth/ if the log has it.
  bool write_report = true;  ///< report.html through scripts/report.py.
  std::function<void(double)> progress;
};

struct ReconstructSummary {
  LocaliseLogSummary localise;
  int64_t contacts = 0;
  int64_t taps = 0;
  double processing_seconds = 0.0;
  double log_seconds = 0.0;
  bool has_truth = false;
  contact::ContactEvaluation contact_accuracy;
  mapping::MapMetrics map_accuracy;
  double trajectory_error_rms_m = 0.0;
  std::string report_note;  ///< Why no report was written, if none was.
  std::string error;

  std::string BriefReport() const;
};

/// False with summary->error when the log cannot be read or the output not
/// written; corrupt records are counted in the summary, never fatal.
bool Reconstruct(const ReconstructOptions& options, ReconstructSummary* summary);

}  // namespace feeler::pipeline
