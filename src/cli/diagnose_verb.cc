// `feeler diagnose LOG -o OUTDIR`: where the sim-to-real gap lies, which
// effect explains it, how far it shrinks once added.
#include <sstream>
#include <stdexcept>

#include "feeler/pipeline/decode_log.h"
#include "feeler/pipeline/diagnose_log.h"
#include "progress_bar.h"
#include "verb.h"

namespace feeler::cli {
namespace {

struct DiagnoseArgs {
  std::string log, output, config_path, model = "default", effects = "all";
  std::vector<std::string> overrides;
  std::vector<std::string> evaluate;  ///< EFFECT=V[,V,V]
  bool evaluate_only = false;
  int folds = 5;
  double min_excess = 0.5;
  std::string noise = "log";
  io::BagTopics topics;
};

int RunDiagnose(const DiagnoseArgs& args) {
  io::LogInfo info;
  std::string error;
  if (!ReadLogInfoForVerb(args.log, &info, &error)) return Fail(error);
  pipeline::DiagnoseLogOptions options;
  options.log = args.log;
  options.output_dir = args.output;
  options.model = args.model;
  options.topics = args.topics;
  if (!options.topics.IsValid(&error)) return Fail(error);
  if (!pipeline::ResolveConfig(info, args.config_path, args.overrides, &options.config,
                               &error))
    return Fail(error);
  options.diagnose.folds = args.folds;
  options.diagnose.gap.min_excess = args.min_excess;
  if (args.noise != "log" && args.noise != "configured")
    return Fail("--noise must be log or configured, got '" + args.noise + "'");
  options.diagnose.calibrate_noise = args.noise == "log";
  if (args.effects != "all") {
    std::stringstream ss(args.effects);
    std::string item;
    while (std::getline(ss, item, ','))
      if (!item.empty()) options.diagnose.effects.push_back(item);
  }
  for (const std::string& e : args.evaluate) {
    const size_t eq = e.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == e.size())
      return Fail("--evaluate: expected EFFECT=VALUE[,VALUE,VALUE], got '" + e + "'");
    diagnosis::CandidateValue cv;
    cv.effect = e.substr(0, eq);
    std::stringstream ss(e.substr(eq + 1));
    std::string item;
    while (std::getline(ss, item, ',')) {
      size_t used = 0;
      double x = 0.0;
      try {
        x = std::stod(item, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != item.size())
        return Fail("--evaluate " + e + ": '" + item + "' is not a number");
      cv.values.push_back(x);
    }
    options.diagnose.evaluate.push_back(cv);
  }
  options.diagnose.evaluate_only = args.evaluate_only;
  if (!options.diagnose.IsValid(&error)) return Fail(error);
  ProgressBar bar("diagnose");
  options.diagnose.progress = [&bar](double f) { bar.Update(f); };
  pipeline::DiagnoseLogSummary summary;
  const bool ok = pipeline::DiagnoseLog(options, &summary);
  bar.Done();
  if (!ok) return Fail(summary.error);
  std::cout << summary.BriefReport() << "wrote " << args.output
            << "/summary.json, report.md, report.html and residuals.csv\n";
  return 0;
}

}  // namespace

Verb AddDiagnoseVerb(CLI::App& app) {
  auto args = std::make_shared<DiagnoseArgs>();
  CLI::App* c = app.add_subcommand(
      "diagnose",
      "sim-to-real gap: replays the model against the log, locates the gap on a channel "
      "× "
      "regime × band grid, ranks the effects of SYSTEM.md §10 by held-out gain");
  c->add_option("LOG", args->log, "log directory or .bag")->required();
  c->add_option("-o,--output", args->output, "output directory")->required();
  c->add_option("--model", args->model,
                "model to diagnose: default (the config), nominal (SYSTEM.md §6) or a "
                "system config file");
  c->add_option("--effects", args->effects,
                "candidates: all, or a comma-separated list of effect ids");
  c->add_option("--folds", args->folds, "K time blocks for the held-out fit (2-50)");
  c->add_option("--min-excess", args->min_excess,
                "excess energy ratio below which no cell counts as a gap");
  c->add_option("--noise", args->noise,
                "noise floor of the gap: log (the moment's finest octave, at most "
                "the configured σ; default) or configured");
  c->add_option(
      "--evaluate", args->evaluate,
      "score a candidate at a given value, not fitted: EFFECT=VALUE (a vector: "
      "x,y,z; drag and added mass as the rod's C_D, C_A), repeatable; "
      "summary.json 'evaluated' (held-out gain, penalty, closure, significant)");
  c->add_flag("--evaluate-only", args->evaluate_only,
              "only the --evaluate values: no ranking, no selection");
  c->add_option("--config", args->config_path, "system config (default: the log's)");
  c->add_option("--set", args->overrides, "config override key=value (repeatable)");
  AddTopicOptions(c, &args->topics);
  return {c, [args]() { return RunDiagnose(*args); }};
}

}  // namespace feeler::cli
