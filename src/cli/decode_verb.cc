// `feeler decode LOGDIR -o OUT.csv`: the haptic stream in SI units.
#include "feeler/io/log_directory.h"
#include "feeler/pipeline/decode_log.h"
#include "progress_bar.h"
#include "verb.h"

namespace feeler::cli {
namespace {

struct DecodeArgs {
  std::string log_dir, output, config_path;
  std::vector<std::string> overrides;
};

int RunDecode(const DecodeArgs& args) {
  io::LogInfo info;
  std::string error;
  if (!ReadLogInfoForVerb(args.log_dir, &info, &error)) return Fail(error);
  pipeline::DecodeLogOptions options;
  options.log_dir = args.log_dir;
  options.output_csv = args.output;
  if (!pipeline::ResolveConfig(info, args.config_path, args.overrides, &options.config,
                               &error))
    return Fail(error);
  ProgressBar bar("decode");
  options.progress = [&bar](double f) { bar.Update(f); };
  pipeline::DecodeLogSummary summary;
  const bool ok = pipeline::DecodeLog(options, &summary);
  bar.Done();
  if (!ok) {
    if (summary.frames_read > 0) std::cerr << summary.BriefReport();
    return Fail(summary.error, ExitCodeFor(summary.error, args.output));
  }
  std::cout << "decoded " << args.log_dir << "/haptic.csv -> " << args.output << "\n"
            << summary.BriefReport();
  return 0;
}

}  // namespace

Verb AddDecodeVerb(CLI::App& app) {
  auto args = std::make_shared<DecodeArgs>();
  auto* cmd = app.add_subcommand("decode", "Decode a log's haptic frames to SI units");
  cmd->add_option("LOGDIR", args->log_dir, "Log directory")->required();
  cmd->add_option("-o,--output", args->output, "Output CSV")->required();
  cmd->add_option("--config", args->config_path,
                  "System config YAML (default: the log's)");
  cmd->add_option("--set", args->overrides, "Override a config key: key=value")
      ->allow_extra_args(false);
  return {cmd, [args] { return RunDecode(*args); }};
}

}  // namespace feeler::cli
