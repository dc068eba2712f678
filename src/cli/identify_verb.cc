// `feeler identify LOGDIR -o OUTDIR`: bench identification of a log.
#include <cstdlib>
#include <filesystem>

#include "feeler/common/run_script.h"
#include "feeler/config/resources.h"
#include "feeler/io/log_directory.h"
#include "feeler/pipeline/decode_log.h"
#include "feeler/pipeline/identify_log.h"
#include "progress_bar.h"
#include "verb.h"

namespace feeler::cli {
namespace {
namespace fs = std::filesystem;

struct IdentifyArgs {
  std::string log_dir, output, config_path;
  std::vector<std::string> overrides;
  std::vector<int> rod_orders{2, 2}, motor_orders{1, 2}, arx_orders{2, 2, 1};
  double band_min = 0.0, band_max = -1.0, validation = 0.3;
  size_t segment = 512;
  std::string weighting = "coherence_relative";
  std::string method = "oe";
  int max_rod_modes = 3;
  double command_delay = 0.0, max_rel_std = 0.02;
  bool manual_rod_orders = false;
  bool no_rod = false, no_plot = false;
};

int RunIdentify(const IdentifyArgs& args) {
  pipeline::IdentifyLogOptions options;
  options.log_dir = args.log_dir;
  options.output_dir = args.output;
  io::LogInfo info;
  std::string error;
  if (!io::ReadLogInfo(args.log_dir, &info, &error)) {
    if (error.find("log.yaml: missing") == std::string::npos) return Fail(error);
    info = io::LogInfo();
    info.directory = args.log_dir;
  }
  if (!pipeline::ResolveConfig(info, args.config_path, args.overrides, &options.config,
                               &error))
    return Fail(error);
  ident::IdentifyOptions& o = options.identify;
  o.method = args.method == "welch" ? ident::IdentifyOptions::Method::kWelchFit
                                    : ident::IdentifyOptions::Method::kOutputError;
  o.rod_auto_order = !args.manual_rod_orders;
  o.max_rod_modes = args.max_rod_modes;
  o.command_delay_s = args.command_delay;
  o.max_relative_std = args.max_rel_std;
  o.rod_numerator_order = args.rod_orders[0];
  o.rod_denominator_order = args.rod_orders[1];
  o.motor_numerator_order = args.motor_orders[0];
  o.motor_denominator_order = args.motor_orders[1];
  o.arx.na = args.arx_orders[0];
  o.arx.nb = args.arx_orders[1];
  o.arx.nk = args.arx_orders[2];
  o.arx.validation_fraction = args.validation;
  o.band_min_rad_s = args.band_min;
  if (args.band_max > 0) o.band_max_rad_s = args.band_max;
  o.welch_segment_length = args.segment;
  o.identify_rod = !args.no_rod;
  using W = ident::TfFitOptions::Weighting;
  o.weighting = args.weighting == "uniform"     ? W::kUniform
                : args.weighting == "relative"  ? W::kInverseMagnitude
                : args.weighting == "coherence" ? W::kCoherence
                                                : W::kCoherenceInverseMagnitude;
  if (!o.IsValid(&error)) return Fail(error);

  ProgressBar bar("identify");
  options.progress = [&bar](double f) { bar.Update(f); };
  pipeline::IdentifyLogSummary summary;
  const bool ok = pipeline::IdentifyLog(options, &summary);
  bar.Done();
  if (!ok) {
    std::cerr << summary.BriefReport();
    return Fail(summary.error, ExitCodeFor(summary.error, args.output));
  }
  std::cout << "identified " << args.log_dir << " -> " << args.output
            << " (frf.csv, tf.yaml, summary.json, report.md)\n"
            << summary.BriefReport();
  if (args.no_plot) return 0;
  std::string plot_error;
  const std::string script = config::FindScript("plot_bode.py");
  if (script.empty())
    plot_error = "scripts/plot_bode.py not found (set FEELER_SCRIPTS_DIR)";
  if (!plot_error.empty() || !common::RunScript(script, {args.output}, "", &plot_error))
    std::cerr << "feeler: warning: " << plot_error
              << " (needs matplotlib); report.md has no bode.png\n";
  else
    std::cout << "bode plots -> " << (fs::path(args.output) / "bode.png").string()
              << "\n";
  return 0;
}

}  // namespace

Verb AddIdentifyVerb(CLI::App& app) {
  auto args = std::make_shared<IdentifyArgs>();
  auto* cmd = app.add_subcommand(
      "identify", "Bench identification: frequency responses, transfer functions, ARX");
  cmd->add_option("LOGDIR", args->log_dir, "Bench log directory")->required();
  cmd->add_option("-o,--output", args->output, "Output directory")->required();
  cmd->add_option("--config", args->config_path,
                  "System config YAML (default: the log's)");
  cmd->add_option("--set", args->overrides, "Override a config key: key=value")
      ->allow_extra_args(false);
  cmd->add_option("--method", args->method,
                  "oe: output-error fits on the true stamps with θ* held (default); "
                  "welch: fits to the Welch responses on the resampled grid")
      ->check(CLI::IsMember({"oe", "welch"}))
      ->capture_default_str();
  cmd->add_option("--rod-orders", args->rod_orders,
                  "Numerator and denominator orders of the rod model θ → Γ "
                  "(2 2: one mode; 4 4: two); default: chosen by validation BIC "
                  "(oe), 2 2 (welch)")
      ->expected(2)
      ->each([args](const std::string&) { args->manual_rod_orders = true; });
  cmd->add_option("--max-rod-modes", args->max_rod_modes,
                  "Automatic rod order: compare 1 … this many modes")
      ->capture_default_str();
  cmd->add_option("--command-delay", args->command_delay,
                  "The servo acts on a command this long after its stamp (s; oe)")
      ->capture_default_str();
  cmd->add_option("--max-rel-std", args->max_rel_std,
                  "Trustworthy band: relative standard error of the fitted response "
                  "at most this (oe)")
      ->capture_default_str();
  cmd->add_option("--motor-orders", args->motor_orders,
                  "Numerator and denominator orders of the motor model θ* → θ")
      ->expected(2)
      ->capture_default_str();
  cmd->add_option("--arx", args->arx_orders, "ARX orders na nb nk")
      ->expected(3)
      ->capture_default_str();
  cmd->add_option("--validation", args->validation,
                  "Held-out fraction of the data for the ARX validation fit")
      ->capture_default_str();
  cmd->add_option("--band-min", args->band_min, "Lower band edge (rad/s)")
      ->capture_default_str();
  cmd->add_option("--band-max", args->band_max,
                  "Upper band edge (rad/s; default: the trustworthy 0.4 × rate)");
  // Checked as a number: "-5" must not wrap to 2^64 − 5 in the size_t.
  cmd->add_option("--segment", args->segment, "Welch segment length (samples)")
      ->capture_default_str()
      ->check(CLI::Range(16.0, 1048576.0));
  cmd->add_option("--weighting", args->weighting,
                  "Transfer-function fit weights: uniform, relative (1/|H|²), "
                  "coherence (γ²) or coherence_relative (γ²/|H|²); coherence suits "
                  "several lightly damped modes")
      ->check(CLI::IsMember({"uniform", "relative", "coherence", "coherence_relative"}))
      ->capture_default_str();
  cmd->add_flag("--no-rod", args->no_rod, "Identify the motor only");
  cmd->add_flag("--no-plot", args->no_plot, "Do not run scripts/plot_bode.py");
  return {cmd, [args] { return RunIdentify(*args); }};
}

}  // namespace feeler::cli
