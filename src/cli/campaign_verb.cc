// `feeler campaign run|merge|slurm`: Monte-Carlo sweeps of independent runs,
// sharded for GNU parallel or a Slurm job array (pipeline/campaign.h).
#include <unistd.h>

#include <climits>
#include <iomanip>

#include "feeler/pipeline/campaign.h"
#include "feeler/pipeline/campaign_merge.h"
#include "verb.h"

namespace feeler::cli {
namespace {

struct CampaignArgs {
  std::string spec, output, shard = "0/1", partition, time_limit = "01:00:00";
  int jobs = 1, shards = 0, max_parallel = 0;
  bool keep = false, retry_failed = false;
  CLI::App* run = nullptr;
  CLI::App* merge = nullptr;
  CLI::App* slurm = nullptr;
};

// The running executable: the steps run the same feeler.
std::string SelfExecutable() {
  char path[PATH_MAX];
  const ssize_t n = readlink("/proc/self/exe", path, sizeof(path) - 1);
  if (n <= 0) return "";
  path[n] = '\0';
  return path;
}

int RunCampaignVerb(const CampaignArgs& args) {
  pipeline::CampaignSpec spec;
  std::string error;
  if (!pipeline::LoadCampaignSpec(args.spec, &spec, &error)) return Fail(error);
  pipeline::CampaignRunOptions options;
  options.output_dir = args.output;
  options.feeler_executable = SelfExecutable();
  options.jobs = args.jobs;
  options.keep_work = args.keep;
  options.retry_failed = args.retry_failed;
  if (!pipeline::CampaignShard::Parse(args.shard, &options.shard, &error))
    return Fail(error);
  std::cout << "campaign " << spec.name << ": " << spec.runs.size() << " runs, shard "
            << args.shard << ", " << args.jobs << " job(s) -> " << args.output
            << std::endl;
  options.progress = [](int done, int total, const pipeline::CampaignRun& run, bool ok,
                        double seconds) {
    std::cout << "[" << done << "/" << total << "] " << run.id << " "
              << (ok ? "ok" : "FAILED") << " " << std::fixed << std::setprecision(1)
              << seconds << " s" << std::endl;
  };
  pipeline::CampaignRunSummary summary;
  if (!pipeline::RunCampaign(spec, options, &summary)) return Fail(summary.error);
  std::cout << summary.BriefReport();
  if (summary.failed > 0)
    std::cout << "failed runs are recorded in " << args.output
              << "/runs/ (status, rc, error); `feeler campaign merge` lists them\n";
  return summary.failed > 0 ? kExitFailed : 0;
}

int MergeCampaignVerb(const CampaignArgs& args) {
  pipeline::CampaignMergeSummary summary;
  if (!pipeline::MergeCampaign(args.output, &summary)) return Fail(summary.error);
  std::cout << summary.BriefReport() << "tables and report.html in " << args.output
            << "\n";
  return 0;
}

int SlurmCampaignVerb(const CampaignArgs& args) {
  pipeline::CampaignSpec spec;
  std::string error;
  if (!pipeline::LoadCampaignSpec(args.spec, &spec, &error)) return Fail(error);
  pipeline::CampaignSlurmOptions options;
  options.output_dir = args.output;
  options.feeler_executable = SelfExecutable();
  options.shards = args.shards;
  options.jobs_per_task = args.jobs;
  options.partition = args.partition;
  options.time_limit = args.time_limit;
  options.max_parallel = args.max_parallel;
  if (!pipeline::WriteCampaignSlurm(spec, options, &error))
    return Fail(error, kExitFailed);
  std::cout << "wrote " << args.output << "/campaign.sbatch, merge.sbatch and submit.sh ("
            << spec.runs.size() << " runs); submit with: bash " << args.output
            << "/submit.sh\n";
  return 0;
}

}  // namespace

Verb AddCampaignVerb(CLI::App& app) {
  auto args = std::make_shared<CampaignArgs>();
  auto* cmd = app.add_subcommand(
      "campaign", "Monte-Carlo campaigns of independent runs (run, merge, slurm)");
  cmd->require_subcommand(1);

  args->run = cmd->add_subcommand("run", "Run a campaign's runs (one shard, resumable)");
  args->run->add_option("SPEC", args->spec, "Campaign spec YAML")->required();
  args->run->add_option("-o,--output", args->output, "Campaign directory")->required();
  args->run->add_option("--shard", args->shard, "i/n: the runs k with k mod n = i");
  args->run->add_option("--jobs", args->jobs, "Runs in parallel")
      ->check(CLI::Range(1, 1024));
  args->run->add_flag("--keep", args->keep, "Keep every run's log and outputs");
  args->run->add_flag("--retry-failed", args->retry_failed, "Run failed runs again");

  args->merge =
      cmd->add_subcommand("merge", "Merge a campaign's runs into tables and report.html");
  args->merge->add_option("DIR", args->output, "Campaign directory")->required();

  args->slurm = cmd->add_subcommand("slurm", "Write a Slurm job array and merge job");
  args->slurm->add_option("SPEC", args->spec, "Campaign spec YAML")->required();
  args->slurm->add_option("-o,--output", args->output, "Campaign directory")->required();
  args->slurm->add_option("--shards", args->shards, "Array size (default min(runs, 64))")
      ->check(CLI::Range(1, 100000));
  args->slurm->add_option("--jobs", args->jobs, "Runs in parallel per array task")
      ->check(CLI::Range(1, 1024));
  args->slurm->add_option("--partition", args->partition, "Slurm partition");
  args->slurm->add_option("--time", args->time_limit, "Time limit per array task");
  args->slurm->add_option("--max-parallel", args->max_parallel,
                          "At most this many array tasks at once (%N)");

  return {cmd, [args] {
            if (args->run->parsed()) return RunCampaignVerb(*args);
            if (args->merge->parsed()) return MergeCampaignVerb(*args);
            return SlurmCampaignVerb(*args);
          }};
}

}  // namespace feeler::cli
