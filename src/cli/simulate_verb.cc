// `feeler simulate SCENARIO.yaml -o LOGDIR`: a log with ground truth.
#include <filesystem>
#include <iomanip>
#include <sstream>

#include "feeler/config/system_config.h"
#include "feeler/io/log_convert.h"
#include "feeler/pipeline/simulate_scenario.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"
#include "progress_bar.h"
#include "verb.h"

namespace feeler::cli {
namespace {

struct SimulateArgs {
  std::string scenario_path, output;
  std::string bag;  ///< Also write the log as this bag (empty: no bag).
  long long seed = 0;
  double duration = 0;
  const CLI::Option* seed_option = nullptr;      ///< Given if count() > 0.
  const CLI::Option* duration_option = nullptr;  ///< Given if count() > 0.
  std::vector<std::string> overrides;
};

// A double with 17 significant digits, which reads back exactly ("nan", "inf"
// as such).
std::string ExactText(double v) {
  std::ostringstream s;
  s << std::setprecision(17) << v;
  return s.str();
}

int RunSimulate(const SimulateArgs& args) {
  std::vector<std::string> overrides = args.overrides;
  // Given values go to the scenario's own checks (range, finite): a negative
  // seed or a duration of -1 or nan is an error, not ignored.
  if (args.seed_option->count() > 0)
    overrides.push_back("seed=" + std::to_string(args.seed));
  if (args.duration_option->count() > 0)
    overrides.push_back("duration_s=" + ExactText(args.duration));
  sim::Scenario scenario;
  config::SystemConfig system;
  std::string error;
  if (!sim::LoadScenario(args.scenario_path, overrides, &scenario, &system, &error))
    return Fail(error);
  // The log's size, estimated from the rates (bytes per row of each file,
  // the truth's pose and antenna rows at the FT rate), against the free space.
  const config::SensorsConfig& r = system.sensors;
  const double log_bytes =
      scenario.duration_s * (r.ft.rate_hz * 260.0 + r.mocap.rate_hz * 110.0 +
                             r.imu.rate_hz * 110.0 + r.depth.rate_hz * 30.0 + 100.0);
  std::error_code ec;
  std::filesystem::path parent = std::filesystem::absolute(args.output, ec);
  while (!parent.empty() && !std::filesystem::exists(parent, ec) &&
         parent != parent.parent_path())
    parent = parent.parent_path();
  const std::filesystem::space_info space = std::filesystem::space(parent, ec);
  if (!ec && log_bytes > static_cast<double>(space.available))
    return Fail(args.output + ": the log needs about " +
                    std::to_string(static_cast<int64_t>(log_bytes / 1e6)) + " MB, " +
                    std::to_string(static_cast<int64_t>(space.available / 1000000)) +
                    " MB are free",
                kExitFailed);
  sim::SimulationOptions options;
  options.output_dir = args.output;
  options.scenario_dir = sim::ScenarioDirectory(args.scenario_path);
  options.config_name = scenario.config;
  ProgressBar bar("simulate " + scenario.name);
  options.progress = [&bar](double f) { bar.Update(f); };
  sim::SimulationSummary summary;
  const bool ok = pipeline::SimulateScenario(scenario, system, options, &summary);
  bar.Done();
  if (!ok) return Fail(summary.error, ExitCodeFor(summary.error, args.output));
  std::cout << "simulated " << scenario.name << " (seed " << scenario.seed << ") -> "
            << args.output << "\n"
            << summary.BriefReport();
  if (!args.bag.empty()) {
    io::LogInfo info;
    info.directory = args.output;
    io::ConvertSummary bag_summary;
    if (!io::WriteBag(info, args.bag, io::BagTopics(), &bag_summary, &error))
      return Fail(error, kExitFailed);
    std::cout << "bag " << args.bag << ": " << bag_summary.BriefReport();
  }
  return 0;
}

}  // namespace

Verb AddSimulateVerb(CLI::App& app) {
  auto args = std::make_shared<SimulateArgs>();
  auto* cmd = app.add_subcommand("simulate", "Simulate a scenario into a log directory");
  cmd->add_option("SCENARIO", args->scenario_path, "Scenario YAML")->required();
  cmd->add_option("-o,--output", args->output, "Output log directory")->required();
  cmd->add_option("--bag", args->bag,
                  "Also write the log as a ROS 1 bag (default topics of LOG_FORMAT.md)")
      ->check([](const std::string& s) {
        return io::IsBagPath(s) ? std::string() : "must end in .bag: " + s;
      });
  args->seed_option =
      cmd->add_option("--seed", args->seed, "Random seed (overrides the scenario's)");
  args->duration_option =
      cmd->add_option("--duration", args->duration, "Simulated seconds");
  cmd->add_option("--set", args->overrides,
                  "Override a scenario key (config.KEY for the system config)");
  return {cmd, [args] { return RunSimulate(*args); }};
}

}  // namespace feeler::cli
