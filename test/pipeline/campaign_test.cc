// Campaign spec expansion, sharding, resume, failure records and the merge,
// with a stand-in `feeler` (a shell script) whose `diagnose` names the effect
// that its `simulate` was told to inject: the bookkeeping is tested apart from
// the verbs (test/campaign_cli_test.sh runs the real ones).
#include "feeler/pipeline/campaign.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "common/temp_dir.h"
#include "feeler/pipeline/campaign_merge.h"

namespace feeler::pipeline {
namespace {

using Json = nlohmann::json;
namespace fs = std::filesystem;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// A scenario file is only passed through to the stand-in, never parsed.
constexpr char kSpec[] = R"(name: demo
scenarios: [wall_a, wall_b]
seeds: {first: 3, count: 2}
effects:
  - id: none
  - id: time_offset
    range: [0.01, 0.03]
    count: 3
    scenarios: [wall_a]
    process: [contact.time_offset_s=0]
configs:
  - name: lo
  - name: hi
    set: ["sensors.ft.noise_std=[0.01,0.01,0.02,0.002,0.002,0.002]"]
steps:
  - simulate
  - verb: diagnose
    args: [--effects, all]
figures:
  top: diagnose:ranking.0.effect
  closure: diagnose:ranking.0.closure
)";

// simulate writes the injected effect and value into the log; diagnose
// ranks it first with parameter 1.05 × value (so "none" is clean); seed 4
// (mod 1000) with config hi fails with an error line, as a verb would.
constexpr char kFakeFeeler[] = R"(#!/bin/bash
verb=$1; shift
if [ "$verb" = simulate ]; then
  out=""; effect=none; value=0; seed=0; noise=lo
  while [ $# -gt 0 ]; do
    case "$1" in
      -o) out=$2; shift ;;
      --seed) seed=$2; shift ;;
      --set) case "$2" in
               effects.*.enabled=true) effect=${2#effects.}; effect=${effect%%.*} ;;
               effects.*.value=*) value=${2#*=} ;;
               config.sensors.ft.noise_std=*) noise=hi ;;
             esac; shift ;;
    esac; shift
  done
  if [ $((seed % 1000)) = 4 ] && [ "$noise" = hi ]; then
    echo "progress 50%"; echo "feeler: simulated failure for seed 4" >&2; exit 2
  fi
  mkdir -p "$out"; echo "$effect $value" > "$out/injected"; exit 0
fi
log=$1; out=$3
mkdir -p "$out"; read -r effect value < "$log/injected"
if [ "$effect" = none ]; then
  echo '{"significant_gap": false, "ranking": [{"effect": "stiffness_scale", "parameter": 1.0, "sigma": 0.1, "closure": 0.01}]}' > "$out/summary.json"
else
  p=$(awk -v v="$value" 'BEGIN{printf "%.6f", 1.05*v}')
  echo "{\"significant_gap\": true, \"ranking\": [{\"effect\": \"$effect\", \"parameter\": $p, \"sigma\": 0.001, \"closure\": 0.9}, {\"effect\": \"added_mass\", \"parameter\": 1, \"sigma\": 1, \"closure\": 0.1}]}" > "$out/summary.json"
fi
)";

struct Fixture {
  testing::TempDir dir{"campaign"};
  std::string spec_path, feeler;
  Fixture() {
    dir.Write("wall_a.yaml", "name: wall_a\n");
    dir.Write("wall_b.yaml", "name: wall_b\n");
    dir.Write("spec.yaml", kSpec);
    dir.Write("feeler", kFakeFeeler);
    spec_path = dir / "spec.yaml";
    feeler = dir / "feeler";
    chmod(feeler.c_str(), 0755);
  }
  CampaignRunOptions Options(const std::string& out) const {
    CampaignRunOptions o;
    o.output_dir = out;
    o.feeler_executable = feeler;
    return o;
  }
};

TEST(CampaignSpec, ExpandsScenariosSeedsDrawsAndConfigsInAFixedOrder) {
  Fixture f;
  CampaignSpec spec;
  std::string error;
  ASSERT_TRUE(LoadCampaignSpec(f.spec_path, &spec, &error)) << error;
  // none: 2 scenarios × 2 seeds × 2 configs; time_offset: 3 draws × 1 × 2 × 2.
  ASSERT_EQ(spec.runs.size(), 8u + 12u);
  EXPECT_EQ(spec.runs[0].id, "00000-wall_a-none-s3-lo");
  EXPECT_EQ(spec.runs[1].id, "00001-wall_a-none-s3-hi");
  EXPECT_EQ(spec.runs[8].id, "00008-wall_a-time_offset.00-s3-lo");
  // Each draw has its own noise seed.
  EXPECT_EQ(spec.runs[12].id, "00012-wall_a-time_offset.01-s1003-lo");
  // The range is evenly spaced with both ends (exact to rounding).
  EXPECT_NEAR(spec.runs[8].value, 0.01, 1e-15);
  EXPECT_NEAR(spec.runs[12].value, 0.02, 1e-15);
  EXPECT_NEAR(spec.runs[19].value, 0.03, 1e-15);
  // Default injection keys, the config's keys on both sides, the effect's
  // process keys only on the processing side.
  const CampaignRun& r = spec.runs[9];  // time_offset draw 0, seed 3, hi
  EXPECT_EQ(r.simulate_sets[0], "effects.time_offset.enabled=true");
  EXPECT_EQ(r.simulate_sets[1], "effects.time_offset.value=0.01");
  EXPECT_EQ(r.simulate_sets[2],
            "config.sensors.ft.noise_std=[0.01,0.01,0.02,0.002,0.002,0.002]");
  ASSERT_EQ(r.process_sets.size(), 2u);
  EXPECT_EQ(r.process_sets[0], "contact.time_offset_s=0");
  EXPECT_TRUE(spec.runs[0].simulate_sets.empty());
  // The same file expands to the same runs.
  CampaignSpec again;
  ASSERT_TRUE(LoadCampaignSpec(f.spec_path, &again, &error));
  for (std::size_t k = 0; k < spec.runs.size(); ++k)
    EXPECT_EQ(again.runs[k].id, spec.runs[k].id);
}

TEST(CampaignSpec, RefusesBadSpecsNamingLineAndKey) {
  Fixture f;
  const std::pair<std::string, std::string> cases[] = {
      {"steps: [simulate]\nscenarios: [wall_a]\nsed: [1]\n",
       "bad.yaml:3: sed: unknown key"},
      {"steps: [simulate]\neffects:\n  - id: warp_drive\n    scenarios: [wall_a]\n",
       "bad.yaml:3: effects[].id: 'warp_drive' is not an effect"},
      {"steps: [simulate, reconstruct]\nscenarios: [wall_a]\nfigures:\n  x: "
       "diagnose:a.b\n",
       "bad.yaml:4: figures.x: step 'diagnose' is not a step"},
      {"steps: [reconstruct]\nscenarios: [wall_a]\n", "simulate must be the first step"},
      {"steps: [simulate]\nscenarios: [nowhere]\n", "scenario 'nowhere' not found"},
      {"steps: [simulate]\nscenarios: [wall_a]\neffects:\n  - id: time_offset\n"
       "    range: [0.03, 0.01]\n    count: 3\n",
       "bad.yaml:5: effects[time_offset].range: needs low < high"},
  };
  for (const auto& [text, message] : cases) {
    f.dir.Write("bad.yaml", text);
    CampaignSpec spec;
    std::string error;
    EXPECT_FALSE(LoadCampaignSpec(f.dir / "bad.yaml", &spec, &error)) << text;
    EXPECT_NE(error.find(message), std::string::npos) << error;
  }
}

TEST(CampaignShard, ShardsPartitionTheRunsByIndexModuloCount) {
  CampaignShard shard;
  std::string error;
  ASSERT_TRUE(CampaignShard::Parse("2/5", &shard, &error));
  EXPECT_EQ(shard.index, 2);
  EXPECT_EQ(shard.count, 5);
  EXPECT_TRUE(shard.Contains(7));
  EXPECT_FALSE(shard.Contains(8));
  for (const char* bad : {"5/5", "-1/3", "1", "1/0", "a/b", "1/3x"})
    EXPECT_FALSE(CampaignShard::Parse(bad, &shard, &error)) << bad;
  EXPECT_NE(error.find("--shard"), std::string::npos);
}

TEST(CampaignRun, RecordsFailuresResumesAndShardsAddUpToTheWholeCampaign) {
  Fixture f;
  CampaignSpec spec;
  std::string error;
  ASSERT_TRUE(LoadCampaignSpec(f.spec_path, &spec, &error)) << error;
  const std::string out = f.dir / "out";
  // Three shards, one after the other (as three machines would).
  int ok = 0, failed = 0, in_shards = 0;
  for (int i = 0; i < 3; ++i) {
    CampaignRunOptions options = f.Options(out);
    options.shard = {i, 3};
    options.jobs = 2;
    CampaignRunSummary summary;
    ASSERT_TRUE(RunCampaign(spec, options, &summary)) << summary.error;
    ok += summary.ok;
    failed += summary.failed;
    in_shards += summary.in_shard;
  }
  EXPECT_EQ(in_shards, 20);
  // Seed 4 with config hi fails: 2 none runs (2 scenarios) + 3 draws.
  EXPECT_EQ(failed, 5);
  EXPECT_EQ(ok, 15);
  const Json failure = Json::parse(ReadFile(out + "/runs/00003-wall_a-none-s4-hi.json"));
  EXPECT_EQ(failure["status"], "failed");
  EXPECT_EQ(failure["rc"], 2);
  EXPECT_EQ(failure["failed_step"], "simulate");
  EXPECT_EQ(failure["error"], "simulate: feeler: simulated failure for seed 4");
  // A failed run keeps its work directory for inspection, an ok one does not.
  EXPECT_TRUE(fs::exists(out + "/work/00003-wall_a-none-s4-hi/simulate.log"));
  EXPECT_FALSE(fs::exists(out + "/work/00000-wall_a-none-s3-lo"));
  const Json hit =
      Json::parse(ReadFile(out + "/runs/00008-wall_a-time_offset.00-s3-lo.json"));
  EXPECT_EQ(hit["figures"]["top"], "time_offset");
  EXPECT_DOUBLE_EQ(hit["figures"]["closure"].get<double>(), 0.9);
  // No temporary file is left behind.
  for (const auto& e : fs::directory_iterator(out + "/runs"))
    EXPECT_EQ(e.path().extension(), ".json") << e.path();

  // Resume: everything is recorded, nothing runs again ...
  CampaignRunSummary again;
  ASSERT_TRUE(RunCampaign(spec, f.Options(out), &again));
  EXPECT_EQ(again.skipped, 20);
  EXPECT_EQ(again.ok + again.failed, 0);
  // ... unless asked to retry the failures (which fail again).
  CampaignRunOptions retry = f.Options(out);
  retry.retry_failed = true;
  ASSERT_TRUE(RunCampaign(spec, retry, &again));
  EXPECT_EQ(again.failed, 5);
  EXPECT_EQ(again.skipped, 15);

  // A different spec in the same directory is refused.
  f.dir.Write("other.yaml", "steps: [simulate]\nscenarios: [wall_a]\n");
  CampaignSpec other;
  ASSERT_TRUE(LoadCampaignSpec(f.dir / "other.yaml", &other, &error));
  CampaignRunSummary refused;
  EXPECT_FALSE(RunCampaign(other, f.Options(out), &refused));
  EXPECT_NE(refused.error.find("another campaign's plan"), std::string::npos);
}

TEST(CampaignMerge, ConfusionMatrixAccuracyAndParameterErrorFromTheRuns) {
  Fixture f;
  CampaignSpec spec;
  std::string error;
  ASSERT_TRUE(LoadCampaignSpec(f.spec_path, &spec, &error)) << error;
  const std::string out = f.dir / "out";
  CampaignRunSummary run;
  ASSERT_TRUE(RunCampaign(spec, f.Options(out), &run));
  CampaignMergeSummary summary;
  ASSERT_TRUE(MergeCampaign(out, &summary)) << summary.error;
  EXPECT_EQ(summary.planned, 20);
  EXPECT_EQ(summary.failed, 5);
  EXPECT_EQ(summary.missing, 0);
  // The stand-in is always right: 9 time_offset logs and 6 clean ones.
  EXPECT_EQ(summary.effect_runs, 9);
  EXPECT_EQ(summary.clean_runs, 6);
  EXPECT_DOUBLE_EQ(summary.top1, 1.0);
  EXPECT_DOUBLE_EQ(summary.false_alarm, 0.0);
  EXPECT_EQ(ReadFile(out + "/confusion.csv"),
            "injected,clean,time_offset\nnone,6,0\ntime_offset,0,9\n");
  const Json d = Json::parse(ReadFile(out + "/diagnosis.json"));
  // Parameter 1.05 × the injected value: +5 % (the stand-in prints 6 decimals).
  const Json& rel = d["per_effect"]["time_offset"]["parameter_rel_error"];
  EXPECT_NEAR(rel["mean"].get<double>(), 0.05, 1e-4);
  EXPECT_EQ(d["per_effect"]["time_offset"]["parameter_within_10_percent"], 1.0);
  // Wilson interval of 9/9: the lower bound 0.701 (z = 1.96).
  EXPECT_NEAR(d["top1_ci"][0].get<double>(), 0.7008, 1e-3);
  // Figures by group, with their t interval; runs.csv lists every run.
  const Json figs = Json::parse(ReadFile(out + "/figures.json"));
  bool found = false;
  for (const Json& g : figs["figures"])
    if (g["figure"] == "closure" && g["effect"] == "time_offset" &&
        g["scenario"] == "*") {
      found = true;
      EXPECT_EQ(g["n"], 9);
      EXPECT_DOUBLE_EQ(g["mean"].get<double>(), 0.9);
      // Every resample of nine equal values has the same median.
      EXPECT_DOUBLE_EQ(g["median_ci_low"].get<double>(), 0.9);
      EXPECT_DOUBLE_EQ(g["median_ci_high"].get<double>(), 0.9);
    }
  EXPECT_TRUE(found);
  std::ifstream csv(out + "/runs.csv");
  int lines = 0;
  for (std::string line; std::getline(csv, line);) ++lines;
  EXPECT_EQ(lines, 21);
  const std::string by = ReadFile(out + "/by_parameter.csv");
  EXPECT_NE(by.find("time_offset,0.02,0.02,top1,3,1,"), std::string::npos) << by;
  const std::string html = ReadFile(out + "/report.html");
  EXPECT_NE(html.find("Confusion matrix"), std::string::npos);
  EXPECT_NE(html.find("simulated failure for seed 4"), std::string::npos);
}

TEST(CampaignMerge, MissingPlanIsAnErrorAndUnfinishedRunsAreCountedMissing) {
  Fixture f;
  CampaignMergeSummary summary;
  EXPECT_FALSE(MergeCampaign(f.dir / "nothing", &summary));
  EXPECT_NE(summary.error.find("plan.json: cannot open"), std::string::npos);
  CampaignSpec spec;
  std::string error;
  ASSERT_TRUE(LoadCampaignSpec(f.spec_path, &spec, &error));
  CampaignRunOptions options = f.Options(f.dir / "out");
  options.shard = {0, 4};
  CampaignRunSummary run;
  ASSERT_TRUE(RunCampaign(spec, options, &run));
  ASSERT_TRUE(MergeCampaign(f.dir / "out", &summary)) << summary.error;
  EXPECT_EQ(summary.missing, 15);  // shards 1–3 not run
  EXPECT_EQ(summary.ok + summary.failed, 5);
}

TEST(CampaignSlurm, WritesAnArrayOverTheShardsAndAMergeAfterIt) {
  Fixture f;
  CampaignSpec spec;
  std::string error;
  ASSERT_TRUE(LoadCampaignSpec(f.spec_path, &spec, &error));
  CampaignSlurmOptions options;
  options.output_dir = f.dir / "out";
  options.feeler_executable = f.feeler;
  options.shards = 6;
  options.jobs_per_task = 2;
  ASSERT_TRUE(WriteCampaignSlurm(spec, options, &error)) << error;
  const std::string array = ReadFile(f.dir / "out/campaign.sbatch");
  EXPECT_NE(array.find("#SBATCH --array=0-5\n"), std::string::npos) << array;
  EXPECT_NE(array.find("#SBATCH --cpus-per-task=2\n"), std::string::npos);
  EXPECT_NE(array.find("--shard \"$SLURM_ARRAY_TASK_ID/6\" --jobs 2"), std::string::npos);
  const std::string submit = ReadFile(f.dir / "out/submit.sh");
  EXPECT_NE(submit.find("--dependency=afterany:\"$array\""), std::string::npos) << submit;
  EXPECT_NE(ReadFile(f.dir / "out/merge.sbatch").find("campaign merge"),
            std::string::npos);
}

}  // namespace
}  // namespace feeler::pipeline
