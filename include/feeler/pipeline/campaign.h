// Campaigns: many independent runs (scenario × seed × effect draw × config),
// each one a chain of `feeler` verbs on one simulated log, run as separate
// processes so that every verb (simulate, reconstruct, identify, diagnose)
// works unchanged. A campaign is sharded (run k belongs to shard k mod n) so
// that GNU parallel or a Slurm job array runs the shards; feeler has no
// scheduler of its own. The spec format is in docs/campaigns.md.
//
//   pipeline::CampaignSpec spec;
//   if (!pipeline::LoadCampaignSpec("data/campaigns/accuracy.yaml", &spec, &error)) ...
//   pipeline::CampaignRunOptions options;
//   options.output_dir = "out/acc";
//   options.feeler_executable = "/usr/bin/feeler";
//   options.shard = {0, 4};  // runs 0, 4, 8, ...
//   pipeline::RunCampaign(spec, options, &summary);
//
// Each run writes `DIR/runs/<id>.json` (temporary file, then rename: a reader
// never sees half a file); a run whose file exists is skipped, so a campaign
// interrupted at any point resumes where it stopped. A failed step is
// recorded in the run's file (step, exit code, the verb's last error line) and
// the other runs go on.
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace feeler::pipeline {

/// One verb applied to a run's log. `simulate` writes the log (`<work>/log`);
/// the others read it and write `<work>/<name>/` (their summary.json there).
struct CampaignStep {
  std::string verb;               ///< simulate | reconstruct | identify | diagnose
  std::string name;               ///< Unique in the spec; default: the verb.
  std::vector<std::string> args;  ///< Extra arguments, passed as they are.
};

/// A figure to collect: the value at `path` (dotted keys, array indices as
/// numbers: `ranking.0.effect`) in step `step`'s summary.json.
struct CampaignFigure {
  std::string name;
  std::string step;
  std::string path;
};

/// One expanded run.
struct CampaignRun {
  int index = 0;         ///< Position in the expansion (fixes the shard).
  std::string id;        ///< Deterministic, unique, a valid file name.
  std::string scenario;  ///< Scenario name (file stem).
  std::string scenario_path;
  int seed = 0;  ///< The listed seed + 1000 · draw (independent noise per draw).
  std::string effect = "none";  ///< SYSTEM.md §10 id, or `none`.
  int draw = 0;                 ///< Index of the parameter draw.
  bool has_value = false;
  double value = 0.0;  ///< The effect's parameter (if has_value).
  std::string config = "default";
  /// `--set` arguments of `feeler simulate` (scenario keys, `config.` keys).
  std::vector<std::string> simulate_sets;
  /// `--set` arguments of the verbs that take a config (reconstruct, diagnose).
  std::vector<std::string> process_sets;
};

struct CampaignSpec {
  std::string name;
  std::string path;       ///< The spec file, absolute.
  double duration_s = 0;  ///< `simulate --duration`; 0: the scenario's own.
  std::vector<CampaignStep> steps;
  std::vector<CampaignFigure> figures;
  std::vector<CampaignRun> runs;  ///< Expanded in a fixed order.
};

/// Loads and expands a campaign spec. Scenario names resolve to a file next
/// to the spec, then to `data/scenarios/<name>.yaml`. False with an error
/// naming file, line, key and reason (unknown keys, wrong types, a figure of
/// an unknown step, steps not starting with simulate, duplicate run ids).
bool LoadCampaignSpec(const std::string& path, CampaignSpec* spec, std::string* error);

/// Which runs a process takes: run k goes to shard k mod count.
struct CampaignShard {
  int index = 0;
  int count = 1;
  /// Parses "i/n" with 0 <= i < n.
  static bool Parse(const std::string& text, CampaignShard* shard, std::string* error);
  bool Contains(int run_index) const { return run_index % count == index; }
};

struct CampaignRunOptions {
  std::string output_dir;
  /// The `feeler` executable the steps run (the running one: /proc/self/exe).
  std::string feeler_executable;
  CampaignShard shard;
  int jobs = 1;               ///< Runs in parallel inside this process.
  bool keep_work = false;     ///< Keep every run's log and outputs (failed runs' always).
  bool retry_failed = false;  ///< Run again the runs recorded as failed.
  /// After each run: runs done in this process, runs to do, the run, ok.
  std::function<void(int done, int total, const CampaignRun& run, bool ok,
                     double seconds)>
      progress;
};

struct CampaignRunSummary {
  int planned = 0;   ///< Runs in the campaign.
  int in_shard = 0;  ///< Runs of this shard.
  int skipped = 0;   ///< Already recorded (resume).
  int ok = 0;
  int failed = 0;
  double seconds = 0.0;
  std::string error;  ///< Why the campaign could not start (false return).
  std::string BriefReport() const;
};

/// Runs the shard's runs that have no result yet. Writes DIR/plan.json (every
/// run's id and parameters; the same for every shard), DIR/spec.yaml (a copy)
/// and DIR/runs/<id>.json. False only if the campaign cannot start (output
/// not writable, DIR holding another campaign's plan); failed runs are
/// recorded and counted, not returned.
bool RunCampaign(const CampaignSpec& spec, const CampaignRunOptions& options,
                 CampaignRunSummary* summary);

/// The Slurm engine: a job array over the shards and a merge job after it.
struct CampaignSlurmOptions {
  std::string output_dir;
  std::string feeler_executable;
  int shards = 0;         ///< Array size; 0: min(runs, 64).
  int jobs_per_task = 1;  ///< --jobs inside each array task (= --cpus-per-task).
  std::string partition;  ///< Empty: the cluster's default.
  std::string time_limit = "01:00:00";  ///< Per array task.
  int max_parallel = 0;                 ///< `%N` throttle of the array; 0: none.
};

/// Writes DIR/campaign.sbatch (`--array=0-(n-1)`, each task runs
/// `feeler campaign run SPEC -o DIR --shard $SLURM_ARRAY_TASK_ID/n`),
/// DIR/merge.sbatch (`feeler campaign merge DIR`) and DIR/submit.sh, which
/// submits the array and then the merge with `--dependency=afterany:<array>`
/// (the merge runs even when some tasks fail, and reports them). False with an
/// error if DIR is not writable.
bool WriteCampaignSlurm(const CampaignSpec& spec, const CampaignSlurmOptions& options,
                        std::string* error);

}  // namespace feeler::pipeline
