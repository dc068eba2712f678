// Gathers a campaign's runs (DIR/plan.json and DIR/runs/*.json, written by
// pipeline::RunCampaign on any number of shards and machines) into tables and
// a report. Confidence intervals are 95 %, two-sided: Student t for means
// (mean ± t(0.975, n−1)·s/√n), percentile bootstrap for medians (2000
// resamples, fixed seed; robust to the few failed reconstructions that make a
// mean's interval meaningless) and Wilson score for proportions (accuracy,
// false-alarm rate), so that a proportion of 0 or 1 still gets an interval.
#pragma once

#include <string>

namespace feeler::pipeline {

struct CampaignMergeSummary {
  int planned = 0;
  int ok = 0;
  int failed = 0;
  int missing = 0;  ///< Planned runs without a result (not run yet, or running).
  /// The diagnosis, over runs that reached the diagnose step (0 runs: none).
  int diagnosed = 0;
  int effect_runs = 0;            ///< Diagnosed runs with an injected effect.
  double top1 = 0.0, top3 = 0.0;  ///< Shares of effect_runs.
  int clean_runs = 0;             ///< Diagnosed runs without an effect.
  double false_alarm = 0.0;       ///< Share of clean_runs with a significant gap.
  std::string error;
  std::string BriefReport() const;
};

/// Writes into `dir`: runs.csv / runs.json (one row per planned run: its
/// parameters, status, exit code, error, figures, diagnosis), figures.csv /
/// figures.json (per figure and group: n, mean, std, t interval, median with its
/// bootstrap interval, 5th and 95th percentiles, min, max), by_parameter.csv (per effect
/// and parameter value or bin), and with a diagnose step confusion.csv and
/// diagnosis.json; report.html shows them. False (with summary->error) if
/// dir/plan.json is missing or unreadable; missing or failed runs are counted.
bool MergeCampaign(const std::string& dir, CampaignMergeSummary* summary);

}  // namespace feeler::pipeline
