// Reconstruct a log through the library (not the CLI): simulate pool_wall for
// a few seconds, then run feeler::pipeline::Reconstruct on the log and print
// the accuracy against its truth.
//
//   ./build/examples/reconstruct_log OUTDIR
#include <cstdio>
#include <string>

#include "feeler/config/yaml_config.h"
#include "feeler/evaluation/reconstruction_evaluation.h"
#include "feeler/pipeline/reconstruct.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

int main(int argc, char** argv) {
  using namespace feeler;
  if (argc < 2) {
    std::fprintf(stderr, "usage: reconstruct_log OUTDIR\n");
    return 2;
  }
  const std::string out = argv[1];
  const std::string scenario_path =
      std::string(FEELER_SOURCE_DIR) + "/data/scenarios/pool_wall.yaml";
  sim::Scenario scenario;
  config::SystemConfig system;
  std::string error;
  if (!sim::LoadScenario(scenario_path, {"duration_s=20"}, &scenario, &system, &error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 2;
  }
  sim::SimulationOptions sim_options;
  sim_options.output_dir = out + "/log";
  sim_options.scenario_dir = sim::ScenarioDirectory(scenario_path);
  sim::SimulationSummary sim_summary;
  if (!sim::Simulate(scenario, system, sim_options, &sim_summary)) {
    std::fprintf(stderr, "%s\n", sim_summary.error.c_str());
    return 1;
  }

  pipeline::ReconstructOptions options;
  options.log_dir = out + "/log";
  options.output_dir = out + "/map";
  options.write_report = false;
  if (!config::LoadSystemConfig(config::DefaultConfigPath(), &options.config, &error)) {
    std::fprintf(stderr, "%s\n", error.c_str());
    return 2;
  }
  // The log is simulated: evaluate the reconstruction against its truth.
  std::unique_ptr<evaluation::ReconstructionEvaluator> evaluator =
      evaluation::ReconstructionEvaluator::ForLog(options.log_dir,
                                                  options.config.tip.radius_m, &error);
  options.evaluator = evaluator.get();
  pipeline::ReconstructSummary summary;
  if (!pipeline::Reconstruct(options, &summary)) {
    std::fprintf(stderr, "%s\n", summary.error.c_str());
    return 1;
  }
  std::printf("%s", summary.BriefReport().c_str());
  // The contacts lie within 2 mm RMS of the true ones on this log.
  return summary.evaluated && summary.accuracy.contacts.error.rms < 0.002 ? 0 : 1;
}
