// `feeler <verb>`: thin front ends over the library. Exit codes: 0 success,
// 1 the job ran but failed, 2 bad input (missing file, invalid config or log).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <iostream>
#include <string>
#include <vector>

#include "feeler/config/yaml_config.h"
#include "feeler/io/log_directory.h"
#include "feeler/pipeline/decode_log.h"
#include "feeler/pipeline/progress.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace {

constexpr int kExitBadInput = 2;

int Fail(const std::string& message) {
  std::cerr << "feeler: " << message << "\n";
  return kExitBadInput;
}

int RunDecode(const std::string& log_dir, const std::string& output,
              const std::string& config_path, const std::vector<std::string>& overrides) {
  using namespace feeler;
  io::LogInfo info;
  std::string error;
  if (!io::ReadLogInfo(log_dir, &info, &error)) {
    // Without log.yaml the haptic stream can still be decoded with the defaults.
    if (error.find("log.yaml: missing") == std::string::npos) return Fail(error);
    std::cerr << "feeler: warning: " << error << "; using the default config\n";
    info.directory = log_dir;
  }
  pipeline::DecodeLogOptions options;
  options.log_dir = log_dir;
  options.output_csv = output;
  if (!pipeline::ResolveConfig(info, config_path, overrides, &options.config, &error))
    return Fail(error);
  pipeline::ProgressBar bar("decode");
  options.progress = [&bar](double f) { bar.Update(f); };
  pipeline::DecodeLogSummary summary;
  const bool ok = pipeline::DecodeLog(options, &summary);
  bar.Done();
  if (!ok) {
    if (summary.frames_read > 0) std::cerr << summary.BriefReport();
    return Fail(summary.error);
  }
  std::cout << "decoded " << log_dir << "/haptic.csv -> " << output << "\n"
            << summary.BriefReport();
  return 0;
}

int RunSimulate(const std::string& scenario_path, const std::string& output, int seed,
                double duration, std::vector<std::string> overrides) {
  using namespace feeler;
  if (seed >= 0) overrides.push_back("seed=" + std::to_string(seed));
  if (duration > 0) overrides.push_back("duration_s=" + std::to_string(duration));
  sim::Scenario scenario;
  config::SystemConfig system;
  std::string error;
  if (!sim::LoadScenario(scenario_path, overrides, &scenario, &system, &error))
    return Fail(error);
  sim::SimulationOptions options;
  options.output_dir = output;
  options.scenario_dir = sim::ScenarioDirectory(scenario_path);
  options.config_name = scenario.config;
  pipeline::ProgressBar bar("simulate " + scenario.name);
  options.progress = [&bar](double f) { bar.Update(f); };
  sim::SimulationSummary summary;
  const bool ok = sim::Simulate(scenario, system, options, &summary);
  bar.Done();
  if (!ok) return Fail(summary.error);
  std::cout << "simulated " << scenario.name << " (seed " << scenario.seed << ") -> "
            << output << "\n"
            << summary.BriefReport();
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"feeler: wall mapping by touch with an active antenna"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "feeler 0.1.0");

  std::string config_path;
  std::vector<std::string> overrides;

  auto* decode = app.add_subcommand("decode", "Decode a log's haptic frames to SI units");
  std::string decode_log, decode_out;
  decode->add_option("LOGDIR", decode_log, "Log directory")->required();
  decode->add_option("-o,--output", decode_out, "Output CSV")->required();
  decode->add_option("--config", config_path, "System config YAML (default: the log's)");
  decode->add_option("--set", overrides, "Override a config key: key=value")
      ->allow_extra_args(false);

  auto* simulate =
      app.add_subcommand("simulate", "Simulate a scenario into a log directory");
  std::string sim_scenario, sim_out;
  int sim_seed = -1;
  double sim_duration = -1;
  std::vector<std::string> sim_overrides;
  simulate->add_option("SCENARIO", sim_scenario, "Scenario YAML")->required();
  simulate->add_option("-o,--output", sim_out, "Output log directory")->required();
  simulate->add_option("--seed", sim_seed, "Random seed (overrides the scenario's)");
  simulate->add_option("--duration", sim_duration, "Simulated seconds");
  simulate->add_option("--set", sim_overrides,
                       "Override a scenario key (config.KEY for the system config)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitBadInput;
  }
  try {
    if (decode->parsed())
      return RunDecode(decode_log, decode_out, config_path, overrides);
    if (simulate->parsed())
      return RunSimulate(sim_scenario, sim_out, sim_seed, sim_duration, sim_overrides);
  } catch (const std::exception& e) {
    return Fail(std::string("internal error: ") + e.what());
  }
  return 0;
}
