// Test helper: `reconstruct` of a log against its ground truth (the log's own
// system config with `overrides`, no report), and its summary.json read back.
// No gtest here (as scenario_run.h): the caller asserts on `ok` and `error`.
#pragma once

#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "feeler/evaluation/reconstruction_evaluation.h"
#include "feeler/io/log_directory.h"
#include "feeler/pipeline/decode_log.h"
#include "feeler/pipeline/reconstruct.h"

namespace feeler::testing {

struct ReconstructRun {
  bool ok = false;
  std::string error;
  pipeline::ReconstructSummary summary;
  nlohmann::json json;  ///< summary.json; discarded (not an object) if unreadable.
};

/// Reconstructs `log` into `out` with the evaluation. `options` gives the rest
/// (poses, patch radius); its log, output, config, report and evaluator are
/// set here.
inline ReconstructRun ReconstructEvaluated(const std::string& log, const std::string& out,
                                           const std::vector<std::string>& overrides = {},
                                           pipeline::ReconstructOptions options = {}) {
  ReconstructRun r;
  options.log_dir = log;
  options.output_dir = out;
  options.write_report = false;
  io::LogInfo info;
  if (!io::ReadLogInfo(log, &info, &r.error) ||
      !pipeline::ResolveConfig(info, "", overrides, &options.config, &r.error))
    return r;
  auto evaluator = evaluation::ReconstructionEvaluator::ForLog(
      log, options.config.tip.radius_m, &r.error);
  if (!evaluator) return r;
  if (options.poses == pipeline::PoseMode::kFree &&
      !evaluator->EnableWallFigures(&r.error))
    return r;
  options.evaluator = evaluator.get();
  if (!pipeline::Reconstruct(options, &r.summary)) {
    r.error = r.summary.error;
    return r;
  }
  std::ifstream f(out + "/summary.json");
  r.json = nlohmann::json::parse(f, nullptr, false);
  r.ok = true;
  return r;
}

}  // namespace feeler::testing
