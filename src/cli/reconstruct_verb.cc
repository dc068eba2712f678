// `feeler reconstruct LOG -o OUTDIR`: the main offline job.
#include "feeler/evaluation/reconstruction_evaluation.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"
#include "feeler/pipeline/decode_log.h"
#include "feeler/pipeline/reconstruct.h"
#include "progress_bar.h"
#include "verb.h"

namespace feeler::cli {
namespace {

struct ReconstructArgs {
  std::string log, output, config_path;
  std::vector<std::string> overrides;
  bool no_report = false;
  std::string poses = "mocap";
  double patch_radius_m = 0.1;
  std::string calibrate;  ///< Empty: the config's estimation.calibration.states.
  double mocap_start_s = 20.0;
  io::BagTopics topics;
};

int RunReconstruct(const ReconstructArgs& args) {
  io::LogInfo info;
  std::string error;
  if (!ReadLogInfoForVerb(args.log, &info, &error)) return Fail(error);
  pipeline::ReconstructOptions options;
  options.log_dir = args.log;
  options.output_dir = args.output;
  options.write_report = !args.no_report;
  options.keep_map_until_exit = true;  // main() ends the process after the verb.
  if (!(args.patch_radius_m >= 0)) return Fail("--patch-radius: must be >= 0");
  options.patch_radius_m = args.patch_radius_m;
  if (!pipeline::ParsePoseMode(args.poses, &options.poses, &error)) return Fail(error);
  options.topics = args.topics;
  if (!options.topics.IsValid(&error)) return Fail(error);
  if (!pipeline::ResolveConfig(info, args.config_path, args.overrides, &options.config,
                               &error))
    return Fail(error);
  if (!args.calibrate.empty() &&
      !pipeline::CheckCalibrationStates(args.calibrate, &error))
    return Fail("--calibrate: " + error);
  const std::string& states = args.calibrate.empty()
                                  ? options.config.estimation.calibration.states
                                  : args.calibrate;
  if (options.poses != pipeline::PoseMode::kBatch && states != "none")
    return Fail(std::string(args.calibrate.empty() ? "estimation.calibration.states"
                                                   : "--calibrate") +
                ": calibration needs --poses batch");
  options.calibrate = args.calibrate;
  if (!(args.mocap_start_s > 0 && args.mocap_start_s < 1e9))
    return Fail("--mocap-start: must be > 0 (s)");
  options.mocap_start_s = args.mocap_start_s;
  // A simulated log is also evaluated against its ground truth.
  std::unique_ptr<evaluation::ReconstructionEvaluator> evaluator =
      evaluation::ReconstructionEvaluator::ForLog(args.log, options.config.tip.radius_m,
                                                  &error);
  if (!error.empty()) std::cerr << "feeler: warning: not evaluated: " << error << "\n";
  if (evaluator && options.poses == pipeline::PoseMode::kFree &&
      !evaluator->EnableWallFigures(&error))
    std::cerr << "feeler: warning: no wall-normal figures: " << error << "\n";
  options.evaluator = evaluator.get();
  ProgressBar bar("reconstruct");
  options.progress = [&bar](double f) { bar.Update(f); };
  pipeline::ReconstructSummary summary;
  const bool ok = pipeline::Reconstruct(options, &summary);
  bar.Done();
  if (!ok) return Fail(summary.error, summary.output_error ? kExitFailed : kExitBadInput);
  for (const std::string& w : summary.localise.warnings)
    std::cerr << "feeler: warning: " << w << "\n";
  std::cout << "reconstructed " << args.log << " -> " << args.output << "\n"
            << summary.BriefReport();
  if (!summary.report_note.empty())
    std::cerr << "feeler: " << summary.report_note << "\n";
  return 0;
}

}  // namespace

Verb AddReconstructVerb(CLI::App& app) {
  auto args = std::make_shared<ReconstructArgs>();
  auto* cmd = app.add_subcommand(
      "reconstruct",
      "Reconstruct the touched wall from a log: map, surface, OctoMap, report");
  cmd->add_option("LOG", args->log, "Log directory or ROS 1 bag (.bag)")->required();
  cmd->add_option("-o,--output", args->output, "Output directory")->required();
  cmd->add_option("--config", args->config_path,
                  "System config YAML (default: the log's)");
  cmd->add_option("--set", args->overrides, "Override a config key: key=value");
  cmd->add_flag("--no-report", args->no_report, "Skip report.html");
  cmd->add_option(
      "--poses", args->poses,
      "Poses of the frames: mocap (smoothed motion capture, default) or "
      "batch (IMU + motion capture + depth + contacts on wall patches, smoothed over "
      "the log) or window (the sliding window replayed over the log) or free "
      "(mocap-free: the window over IMU, depth and contacts on the walls touched in "
      "the first --mocap-start seconds, the only motion capture used)");
  cmd->add_option("--mocap-start", args->mocap_start_s,
                  "Free: seconds of motion capture at the start; it must cover a few "
                  "sweeps on every wall (default 20)");
  cmd->add_option("--patch-radius", args->patch_radius_m,
                  "Batch: size of the wall patches estimated with the poses (m, "
                  "default 0.1); 0 leaves the contacts out of the smoother");
  cmd->add_option("--calibrate", args->calibrate,
                  "Batch: calibration states estimated with the poses: none, all, or a "
                  "comma list of stiffness_scale, encoder_offset, ft_bias_drift, "
                  "time_offset, mocap_lever_arm (default: the config's "
                  "estimation.calibration.states, none)");
  AddTopicOptions(cmd, &args->topics);
  return {cmd, [args] { return RunReconstruct(*args); }};
}

}  // namespace feeler::cli
