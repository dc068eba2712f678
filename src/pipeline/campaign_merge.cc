#include "feeler/pipeline/campaign_merge.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>
#include <tuple>
#include <vector>

#include "campaign_io.h"
#include "feeler/common/check.h"
#include "feeler/common/error.h"

namespace feeler::pipeline {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

// t(0.975, df) for df = 1..30; beyond, interpolated in 1/df towards 1.960.
double TQuantile975(int df) {
  static const double kTable[] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306,
                                  2.262,  2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120,
                                  2.110,  2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
                                  2.060,  2.056, 2.052, 2.048, 2.045, 2.042};
  FEELER_CHECK(df >= 1);
  if (df <= 30) return kTable[df - 1];
  // 1/df interpolation between 30 (2.042) and infinity (1.960): within 0.002
  // of the exact quantile for df 40, 60, 120.
  return 1.960 + (2.042 - 1.960) * 30.0 / df;
}

struct Stats {
  int n = 0;
  double mean = NAN, std = NAN, ci_low = NAN, ci_high = NAN;
  double median = NAN, p05 = NAN, p95 = NAN, min = NAN, max = NAN;
  double median_ci_low = NAN, median_ci_high = NAN;  ///< Bootstrap percentile.
};

double Quantile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return NAN;
  const double at = q * (sorted.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(at));
  const std::size_t hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (at - lo) * (sorted[hi] - sorted[lo]);
}

Stats Describe(std::vector<double> v) {
  Stats s;
  s.n = static_cast<int>(v.size());
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / s.n;
  s.min = v.front();
  s.max = v.back();
  s.median = Quantile(v, 0.5);
  s.p05 = Quantile(v, 0.05);
  s.p95 = Quantile(v, 0.95);
  if (s.n >= 2) {
    double ss = 0;
    for (double x : v) ss += (x - s.mean) * (x - s.mean);
    s.std = std::sqrt(ss / (s.n - 1));
    const double half =
        TQuantile975(s.n - 1) * s.std / std::sqrt(static_cast<double>(s.n));
    s.ci_low = s.mean - half;
    s.ci_high = s.mean + half;
    // The median's 95 % percentile-bootstrap interval (2000 resamples, fixed
    // seed: the same runs merge to the same tables), for heavy-tailed figures
    // where a few bad runs make the t interval of the mean meaningless.
    std::mt19937 rng(1);
    std::uniform_int_distribution<std::size_t> pick(0, v.size() - 1);
    std::vector<double> medians(2000), sample(v.size());
    for (double& m : medians) {
      for (double& x : sample) x = v[pick(rng)];
      std::sort(sample.begin(), sample.end());
      m = Quantile(sample, 0.5);
    }
    std::sort(medians.begin(), medians.end());
    s.median_ci_low = Quantile(medians, 0.025);
    s.median_ci_high = Quantile(medians, 0.975);
  }
  return s;
}

// Wilson score interval (95 %) for k successes in n.
std::pair<double, double> Wilson(int k, int n) {
  if (n == 0) return {NAN, NAN};
  const double z = 1.959964, p = static_cast<double>(k) / n;
  const double d = 1 + z * z / n;
  const double c = (p + z * z / (2 * n)) / d;
  const double h = z * std::sqrt(p * (1 - p) / n + z * z / (4.0 * n * n)) / d;
  return {std::max(0.0, c - h), std::min(1.0, c + h)};
}

Json Num(double x) { return std::isfinite(x) ? Json(x) : Json(); }

Json StatsJson(const Stats& s) {
  return {{"n", s.n},
          {"mean", Num(s.mean)},
          {"std", Num(s.std)},
          {"ci_low", Num(s.ci_low)},
          {"ci_high", Num(s.ci_high)},
          {"median", Num(s.median)},
          {"median_ci_low", Num(s.median_ci_low)},
          {"median_ci_high", Num(s.median_ci_high)},
          {"p05", Num(s.p05)},
          {"p95", Num(s.p95)},
          {"min", Num(s.min)},
          {"max", Num(s.max)}};
}

std::string Csv(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

std::string Text(const Json& v) {
  if (v.is_null()) return "";
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number_float()) {
    std::ostringstream s;
    s << std::setprecision(10) << v.get<double>();
    return s.str();
  }
  return v.dump();
}

std::string Fmt(double x, int digits = 4) {
  if (!std::isfinite(x)) return "–";
  std::ostringstream s;
  s << std::setprecision(digits) << x;
  return s.str();
}

std::string Html(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '<')
      out += "&lt;";
    else if (c == '>')
      out += "&gt;";
    else if (c == '&')
      out += "&amp;";
    else if (c == '"')
      out += "&quot;";
    else
      out += c;
  }
  return out;
}

struct Run {
  Json plan;    ///< id, index, scenario, seed, effect, draw, value, config
  Json result;  ///< The run's file (null if missing).
  std::string status = "missing";
  std::string diagnosed;   ///< Top-1 label, "" if no diagnosis.
  int injected_rank = -1;  ///< Rank of the injected effect in the ranking.
  Json injected_entry;     ///< Its ranking entry.
};

bool IsNumber(const Json& v) { return v.is_number() || v.is_boolean(); }
double AsNumber(const Json& v) {
  return v.is_boolean() ? (v.get<bool>() ? 1.0 : 0.0) : v.get<double>();
}

// SVG: points with interval bars against x.
std::string PlotWithBars(const std::vector<double>& x, const std::vector<double>& y,
                         const std::vector<double>& lo, const std::vector<double>& hi,
                         const std::string& x_label, const std::string& y_label) {
  const double W = 420, H = 220, L = 60, R = 10, T = 10, B = 40;
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  for (std::size_t i = 0; i < x.size(); ++i) {
    x0 = std::min(x0, x[i]);
    x1 = std::max(x1, x[i]);
    for (double v : {y[i], lo[i], hi[i]})
      if (std::isfinite(v)) y0 = std::min(y0, v), y1 = std::max(y1, v);
  }
  if (!(x1 > x0)) x0 -= 0.5, x1 += 0.5;
  if (!(y1 > y0))
    y0 -= 0.5 * std::max(1e-12, std::fabs(y0)),
        y1 += 0.5 * std::max(1e-12, std::fabs(y1));
  auto px = [&](double v) { return L + (v - x0) / (x1 - x0) * (W - L - R); };
  auto py = [&](double v) { return H - B - (v - y0) / (y1 - y0) * (H - T - B); };
  std::ostringstream s;
  s << "<svg width='" << W << "' height='" << H << "' style='background:#fafafa'>";
  s << "<line x1='" << L << "' y1='" << H - B << "' x2='" << W - R << "' y2='" << H - B
    << "' stroke='#444'/><line x1='" << L << "' y1='" << T << "' x2='" << L << "' y2='"
    << H - B << "' stroke='#444'/>";
  s << "<text x='" << L << "' y='" << H - B + 14 << "' font-size='10'>" << Fmt(x0)
    << "</text>"
    << "<text x='" << W - R << "' y='" << H - B + 14
    << "' font-size='10' text-anchor='end'>" << Fmt(x1) << "</text><text x='"
    << (L + W) / 2 << "' y='" << H - 8 << "' font-size='11' text-anchor='middle'>"
    << Html(x_label) << "</text>";
  s << "<text x='" << L - 4 << "' y='" << H - B << "' font-size='10' text-anchor='end'>"
    << Fmt(y0) << "</text><text x='" << L - 4 << "' y='" << T + 10
    << "' font-size='10' text-anchor='end'>" << Fmt(y1) << "</text><text x='12' y='"
    << (T + H - B) / 2 << "' font-size='11' transform='rotate(-90 12 " << (T + H - B) / 2
    << ")' text-anchor='middle'>" << Html(y_label) << "</text>";
  std::string path;
  for (std::size_t i = 0; i < x.size(); ++i) {
    if (!std::isfinite(y[i])) continue;
    if (std::isfinite(lo[i]) && std::isfinite(hi[i]))
      s << "<line x1='" << px(x[i]) << "' y1='" << py(lo[i]) << "' x2='" << px(x[i])
        << "' y2='" << py(hi[i]) << "' stroke='#1f77b4'/>";
    s << "<circle cx='" << px(x[i]) << "' cy='" << py(y[i]) << "' r='3' fill='#1f77b4'/>";
    path += (path.empty() ? "M" : "L") + Fmt(px(x[i]), 6) + "," + Fmt(py(y[i]), 6);
  }
  if (!path.empty())
    s << "<path d='" << path << "' fill='none' stroke='#1f77b4' stroke-opacity='0.4'/>";
  s << "</svg>";
  return s.str();
}

// SVG: histogram of v with the mean and its interval.
std::string Histogram(const std::vector<double>& v, const Stats& st,
                      const std::string& label) {
  const double W = 420, H = 180, L = 40, R = 10, T = 10, B = 36;
  const int bins = 20;
  double x0 = st.min, x1 = st.max;
  if (!(x1 > x0))
    x0 -= 0.5 * std::max(1e-12, std::fabs(x0)),
        x1 += 0.5 * std::max(1e-12, std::fabs(x1));
  std::vector<int> count(bins, 0);
  for (double x : v)
    count[std::min(bins - 1, static_cast<int>((x - x0) / (x1 - x0) * bins))]++;
  const int top = std::max(1, *std::max_element(count.begin(), count.end()));
  auto px = [&](double x) { return L + (x - x0) / (x1 - x0) * (W - L - R); };
  std::ostringstream s;
  s << "<svg width='" << W << "' height='" << H << "' style='background:#fafafa'>";
  const double bw = (W - L - R) / bins;
  for (int i = 0; i < bins; ++i) {
    const double h = (H - T - B) * count[i] / top;
    s << "<rect x='" << L + i * bw << "' y='" << H - B - h << "' width='" << bw - 1
      << "' height='" << h << "' fill='#9ecae1'/>";
  }
  if (std::isfinite(st.ci_low))
    s << "<rect x='" << px(st.ci_low) << "' y='" << T << "' width='"
      << std::max(1.0, px(st.ci_high) - px(st.ci_low)) << "' height='" << H - T - B
      << "' fill='#d62728' fill-opacity='0.2'/>";
  s << "<line x1='" << px(st.mean) << "' y1='" << T << "' x2='" << px(st.mean) << "' y2='"
    << H - B << "' stroke='#d62728'/>";
  s << "<text x='" << L << "' y='" << H - B + 14 << "' font-size='10'>" << Fmt(x0)
    << "</text>"
    << "<text x='" << W - R << "' y='" << H - B + 14
    << "' font-size='10' text-anchor='end'>" << Fmt(x1) << "</text><text x='"
    << (L + W) / 2 << "' y='" << H - 6 << "' font-size='11' text-anchor='middle'>"
    << Html(label) << " (n " << st.n << ", max count " << top << ")</text></svg>";
  return s.str();
}

}  // namespace

std::string CampaignMergeSummary::BriefReport() const {
  std::ostringstream s;
  s << "runs: " << planned << " planned, " << ok << " ok, " << failed << " failed, "
    << missing << " missing\n";
  if (diagnosed > 0) {
    s << std::fixed << std::setprecision(1) << "diagnosis: " << diagnosed
      << " runs; top-1 " << 100 * top1 << " %, top-3 " << 100 * top3 << " % of "
      << effect_runs << " with an effect; false alarms " << 100 * false_alarm << " % of "
      << clean_runs << " clean\n";
  }
  return s.str();
}

bool MergeCampaign(const std::string& dir_text, CampaignMergeSummary* summary) {
  FEELER_CHECK(summary != nullptr);
  *summary = CampaignMergeSummary();
  const fs::path dir(dir_text);
  Json plan;
  {
    std::ifstream in(dir / "plan.json");
    if (!in)
      return common::Fail(
          &summary->error,
          (dir / "plan.json").string() +
              ": cannot open (not a campaign directory, or no shard started)");
    try {
      plan = Json::parse(in);
    } catch (const Json::exception& e) {
      return common::Fail(&summary->error,
                          (dir / "plan.json").string() + ": " + e.what());
    }
  }
  std::vector<std::string> figure_names;
  for (const Json& f : plan.value("figures", Json::array()))
    figure_names.push_back(f["name"]);

  std::vector<Run> runs;
  for (const Json& p : plan["runs"]) {
    Run run;
    run.plan = p;
    std::ifstream in(dir / "runs" / (p["id"].get<std::string>() + ".json"));
    if (in) {
      try {
        run.result = Json::parse(in);
        run.status = run.result.value("status", "failed");
      } catch (const Json::exception&) {
        run.status = "failed";
        run.result = {{"error", "result file is not valid JSON"}};
      }
    }
    const std::string effect = p["effect"];
    if (run.status == "ok" && run.result.contains("diagnosis")) {
      const Json& d = run.result["diagnosis"];
      const Json& ranking = d["ranking"];
      const bool gap = d["significant_gap"].is_boolean()
                           ? d["significant_gap"].get<bool>()
                           : !ranking.empty();
      run.diagnosed = !gap || ranking.empty()
                          ? "clean"
                          : ranking[0].value("effect", std::string("?"));
      for (std::size_t i = 0; i < ranking.size(); ++i)
        if (ranking[i].value("effect", std::string()) == effect) {
          run.injected_rank = gap ? static_cast<int>(i) : -1;
          run.injected_entry = ranking[i];
          break;
        }
    } else if (run.status == "failed" &&
               std::find(plan["steps"].begin(), plan["steps"].end(), "diagnose") !=
                   plan["steps"].end()) {
      run.diagnosed = "";  // not counted; reported among the failures
    }
    ++(run.status == "ok"        ? summary->ok
       : run.status == "missing" ? summary->missing
                                 : summary->failed);
    runs.push_back(std::move(run));
  }
  summary->planned = static_cast<int>(runs.size());

  std::string error;
  auto write = [&](const std::string& name, const std::string& text) {
    if (!WriteFileAtomically((dir / name).string(), text, &error)) {
      summary->error = error;
      return false;
    }
    return true;
  };

  // runs.csv / runs.json.
  {
    std::ostringstream csv;
    csv << "id,index,scenario,seed,effect,draw,value,config,status,rc,seconds,error,"
           "diagnosed,"
           "injected_rank,parameter,sigma,closure";
    for (const std::string& f : figure_names) csv << "," << Csv(f);
    csv << "\n";
    Json all = Json::array();
    for (const Run& r : runs) {
      const Json& p = r.plan;
      const Json& e = r.injected_entry;
      csv << Csv(p["id"]) << "," << p["index"] << "," << Csv(p["scenario"]) << ","
          << p["seed"] << "," << Csv(p["effect"]) << "," << p["draw"] << ","
          << Text(p["value"]) << "," << Csv(p["config"]) << "," << r.status << ","
          << (r.result.is_null() ? "" : Text(r.result.value("rc", Json()))) << ","
          << (r.result.is_null() ? "" : Text(r.result.value("seconds", Json()))) << ","
          << Csv(r.result.is_null() ? "" : Text(r.result.value("error", Json()))) << ","
          << Csv(r.diagnosed) << ","
          << (r.injected_rank >= 0 ? std::to_string(r.injected_rank + 1) : "") << ","
          << (e.is_object() ? Text(e.value("parameter", Json())) : "") << ","
          << (e.is_object() ? Text(e.value("sigma", Json())) : "") << ","
          << (e.is_object() ? Text(e.value("closure", Json())) : "");
      for (const std::string& f : figure_names)
        csv << ","
            << Csv(r.status == "ok" ? Text(r.result["figures"].value(f, Json())) : "");
      csv << "\n";
      Json j = p;
      j["status"] = r.status;
      if (!r.result.is_null()) {
        for (const char* k :
             {"rc", "error", "failed_step", "seconds", "figures", "diagnosis"})
          if (r.result.contains(k)) j[k] = r.result[k];
      }
      if (!r.diagnosed.empty()) j["diagnosed"] = r.diagnosed;
      all.push_back(j);
    }
    if (!write("runs.csv", csv.str()) || !write("runs.json", all.dump(2) + "\n"))
      return false;
  }

  // Figures by group: every (effect, scenario, config), each of them alone,
  // and all runs.
  struct GroupKey {
    std::string effect, scenario, config;
    bool operator<(const GroupKey& o) const {
      return std::tie(effect, scenario, config) <
             std::tie(o.effect, o.scenario, o.config);
    }
  };
  std::set<std::string> effects, scenarios, configs;
  for (const Run& r : runs) {
    effects.insert(r.plan["effect"].get<std::string>());
    scenarios.insert(r.plan["scenario"].get<std::string>());
    configs.insert(r.plan["config"].get<std::string>());
  }
  std::map<std::string, std::map<GroupKey, std::vector<double>>>
      values;  // figure → group
  std::map<std::string, std::vector<double>> all_values;
  for (const Run& r : runs) {
    if (r.status != "ok") continue;
    const std::string e = r.plan["effect"], s = r.plan["scenario"], c = r.plan["config"];
    for (const std::string& f : figure_names) {
      const Json v = r.result["figures"].value(f, Json());
      if (!IsNumber(v)) continue;
      const double x = AsNumber(v);
      if (!std::isfinite(x)) continue;
      std::vector<GroupKey> keys = {{e, s, c}, {"*", "*", "*"}};
      if (effects.size() > 1) keys.push_back({e, "*", "*"});
      if (scenarios.size() > 1) keys.push_back({"*", s, "*"});
      if (configs.size() > 1) keys.push_back({"*", "*", c});
      if (scenarios.size() > 1 && configs.size() > 1) keys.push_back({"*", s, c});
      for (const GroupKey& k : keys) values[f][k].push_back(x);
      all_values[f].push_back(x);
    }
  }
  Json figures_json = Json::array();
  std::ostringstream fcsv;
  fcsv << "figure,effect,scenario,config,n,mean,std,ci_low,ci_high,median,median_ci_low,"
          "median_ci_high,p05,p95,min,max\n";
  for (const std::string& f : figure_names) {
    for (const auto& [key, v] : values[f]) {
      const Stats st = Describe(v);
      Json j = {{"figure", f},
                {"effect", key.effect},
                {"scenario", key.scenario},
                {"config", key.config}};
      j.update(StatsJson(st));
      figures_json.push_back(j);
      fcsv << Csv(f) << "," << Csv(key.effect) << "," << Csv(key.scenario) << ","
           << Csv(key.config);
      for (const char* k :
           {"n", "mean", "std", "ci_low", "ci_high", "median", "median_ci_low",
            "median_ci_high", "p05", "p95", "min", "max"})
        fcsv << "," << Text(j[k]);
      fcsv << "\n";
    }
  }
  if (!write("figures.csv", fcsv.str()) ||
      !write(
          "figures.json",
          Json(
              {{"interval",
                "95 %: Student t on the mean, percentile bootstrap (2000) on the median"},
               {"figures", figures_json}})
                  .dump(2) +
              "\n"))
    return false;

  // Against the effect's parameter: per effect, per value (at most 12
  // distinct values) or per equal-width bin (8).
  struct Bin {
    double low, high;
    std::vector<const Run*> runs;
  };
  std::map<std::string, std::vector<Bin>> bins_by_effect;
  for (const std::string& effect : effects) {
    std::vector<const Run*> with_value;
    for (const Run& r : runs)
      if (r.plan["effect"] == effect && r.plan["value"].is_number())
        with_value.push_back(&r);
    if (with_value.empty()) continue;
    std::set<double> distinct;
    for (const Run* r : with_value) distinct.insert(r->plan["value"].get<double>());
    std::vector<Bin> bins;
    if (distinct.size() <= 12) {
      for (double v : distinct) bins.push_back({v, v, {}});
      for (const Run* r : with_value)
        for (Bin& b : bins)
          if (b.low == r->plan["value"].get<double>()) b.runs.push_back(r);
    } else {
      const double lo = *distinct.begin(), hi = *distinct.rbegin();
      const int n = 8;
      for (int i = 0; i < n; ++i)
        bins.push_back({lo + (hi - lo) * i / n, lo + (hi - lo) * (i + 1) / n, {}});
      for (const Run* r : with_value) {
        const int i = std::min(
            n - 1,
            static_cast<int>((r->plan["value"].get<double>() - lo) / (hi - lo) * n));
        bins[i].runs.push_back(r);
      }
    }
    bins_by_effect[effect] = bins;
  }
  std::ostringstream pcsv;
  pcsv << "effect,value_low,value_high,quantity,n,estimate,ci_low,ci_high,interval\n";
  // For the report: effect → quantity → (x, y, lo, hi).
  std::map<std::string, std::map<std::string, std::vector<std::array<double, 4>>>> curves;
  for (const auto& [effect, bins] : bins_by_effect) {
    for (const Bin& b : bins) {
      const double mid = 0.5 * (b.low + b.high);
      auto row = [&](const std::string& q, int n, double est, double lo, double hi,
                     const char* interval) {
        pcsv << Csv(effect) << "," << Fmt(b.low, 10) << "," << Fmt(b.high, 10) << ","
             << Csv(q) << "," << n << "," << Text(Num(est)) << "," << Text(Num(lo)) << ","
             << Text(Num(hi)) << "," << interval << "\n";
        curves[effect][q].push_back({mid, est, lo, hi});
      };
      for (const std::string& f : figure_names) {
        std::vector<double> v;
        for (const Run* r : b.runs) {
          if (r->status != "ok") continue;
          const Json x = r->result["figures"].value(f, Json());
          if (IsNumber(x) && std::isfinite(AsNumber(x))) v.push_back(AsNumber(x));
        }
        if (v.empty()) continue;
        const Stats st = Describe(v);
        row(f, st.n, st.mean, st.ci_low, st.ci_high, "t");
      }
      int n = 0, hits = 0;
      std::vector<double> rel;
      for (const Run* r : b.runs) {
        if (r->diagnosed.empty()) continue;
        ++n;
        hits += r->diagnosed == effect;
        const double value = r->plan["value"].get<double>();
        const Json par = r->injected_entry.is_object()
                             ? r->injected_entry.value("parameter", Json())
                             : Json();
        if (par.is_number() && value != 0)
          rel.push_back((par.get<double>() - value) / std::fabs(value));
      }
      if (n > 0) {
        const auto [lo, hi] = Wilson(hits, n);
        row("top1", n, static_cast<double>(hits) / n, lo, hi, "wilson");
      }
      if (!rel.empty()) {
        const Stats st = Describe(rel);
        row("parameter_rel_error", st.n, st.mean, st.ci_low, st.ci_high, "t");
      }
    }
  }
  if (!write("by_parameter.csv", pcsv.str())) return false;

  // The diagnosis: confusion matrix, top-1 / top-3, false alarms, parameter
  // error and closure per effect.
  Json diagnosis;
  std::vector<std::string> row_labels, col_labels;
  std::map<std::string, std::map<std::string, int>> confusion;
  for (const Run& r : runs) {
    if (r.diagnosed.empty()) continue;
    ++summary->diagnosed;
    confusion[r.plan["effect"]][r.diagnosed]++;
  }
  if (summary->diagnosed > 0) {
    for (const Json& p : plan["runs"]) {
      const std::string e = p["effect"];
      if (confusion.count(e) &&
          std::find(row_labels.begin(), row_labels.end(), e) == row_labels.end())
        row_labels.push_back(e);
    }
    std::set<std::string> cols;
    for (const auto& [row, c] : confusion)
      for (const auto& [col, n] : c) cols.insert(col);
    if (cols.count("clean")) col_labels.push_back("clean");
    for (const std::string& e : row_labels)
      if (e != "none" && cols.count(e)) col_labels.push_back(e);
    for (const std::string& c : cols)
      if (std::find(col_labels.begin(), col_labels.end(), c) == col_labels.end())
        col_labels.push_back(c);
    std::ostringstream ccsv;
    ccsv << "injected";
    for (const std::string& c : col_labels) ccsv << "," << Csv(c);
    ccsv << "\n";
    for (const std::string& row : row_labels) {
      ccsv << Csv(row);
      for (const std::string& c : col_labels) ccsv << "," << confusion[row][c];
      ccsv << "\n";
    }
    if (!write("confusion.csv", ccsv.str())) return false;

    int top1 = 0, top3 = 0, false_alarms = 0;
    Json per_effect = Json::object();
    for (const std::string& effect : row_labels) {
      int n = 0, h1 = 0, h3 = 0;
      std::vector<double> rel, closure;
      int within10 = 0;
      for (const Run& r : runs) {
        if (r.diagnosed.empty() || r.plan["effect"] != effect) continue;
        ++n;
        if (effect == "none") {
          h1 += r.diagnosed == "clean";
          continue;
        }
        h1 += r.injected_rank == 0;
        h3 += r.injected_rank >= 0 && r.injected_rank < 3;
        if (r.injected_entry.is_object()) {
          const Json par = r.injected_entry.value("parameter", Json());
          const Json clo = r.injected_entry.value("closure", Json());
          if (par.is_number() && r.plan["value"].is_number() &&
              r.plan["value"].get<double>() != 0) {
            const double v = r.plan["value"].get<double>();
            rel.push_back((par.get<double>() - v) / std::fabs(v));
            within10 += std::fabs(rel.back()) <= 0.1;
          }
          if (clo.is_number()) closure.push_back(clo.get<double>());
        }
      }
      Json j;
      j["runs"] = n;
      const auto [l1, u1] = Wilson(h1, n);
      if (effect == "none") {
        j["reported_clean"] = static_cast<double>(h1) / n;
        j["reported_clean_ci"] = {l1, u1};
        summary->clean_runs = n;
        false_alarms = n - h1;
      } else {
        const auto [l3, u3] = Wilson(h3, n);
        j["top1"] = static_cast<double>(h1) / n;
        j["top1_ci"] = {l1, u1};
        j["top3"] = static_cast<double>(h3) / n;
        j["top3_ci"] = {l3, u3};
        j["parameter_rel_error"] = StatsJson(Describe(rel));
        j["parameter_within_10_percent"] =
            rel.empty() ? Json() : Json(double(within10) / rel.size());
        j["closure"] = StatsJson(Describe(closure));
        summary->effect_runs += n;
        top1 += h1;
        top3 += h3;
      }
      per_effect[effect] = j;
    }
    summary->top1 = summary->effect_runs ? double(top1) / summary->effect_runs : NAN;
    summary->top3 = summary->effect_runs ? double(top3) / summary->effect_runs : NAN;
    summary->false_alarm =
        summary->clean_runs ? double(false_alarms) / summary->clean_runs : NAN;
    const auto t1 = Wilson(top1, summary->effect_runs),
               t3 = Wilson(top3, summary->effect_runs),
               fa = Wilson(false_alarms, summary->clean_runs);
    diagnosis = {{"interval", "95 % Wilson score for shares, Student t for means"},
                 {"diagnosed_runs", summary->diagnosed},
                 {"effect_runs", summary->effect_runs},
                 {"top1", Num(summary->top1)},
                 {"top1_ci", {Num(t1.first), Num(t1.second)}},
                 {"top3", Num(summary->top3)},
                 {"top3_ci", {Num(t3.first), Num(t3.second)}},
                 {"clean_runs", summary->clean_runs},
                 {"false_alarm_rate", Num(summary->false_alarm)},
                 {"false_alarm_ci", {Num(fa.first), Num(fa.second)}},
                 {"per_effect", per_effect}};
    Json matrix = Json::object();
    for (const std::string& row : row_labels)
      for (const std::string& c : col_labels) matrix[row][c] = confusion[row][c];
    diagnosis["confusion"] = matrix;
    if (!write("diagnosis.json", diagnosis.dump(2) + "\n")) return false;
  }

  // report.html.
  std::ostringstream h;
  h << "<!DOCTYPE html><html><head><meta charset='utf-8'><title>campaign "
    << Html(plan.value("campaign", std::string())) << "</title><style>"
    << "body{font-family:sans-serif;margin:2em;max-width:70em}table{border-collapse:"
       "collapse;"
       "margin:1em 0}td,th{border:1px solid #ccc;padding:3px 7px;text-align:right}"
       "th{background:#eee}td.l{text-align:left}</style></head><body>";
  h << "<h1>Campaign " << Html(plan.value("campaign", std::string())) << "</h1>"
    << "<p>Spec <code>" << Html(plan.value("spec", std::string()))
    << "</code>. Runs: " << summary->planned << " planned, " << summary->ok << " ok, "
    << summary->failed << " failed, " << summary->missing
    << " missing. Intervals: 95 %, Student t on means, "
    << "Wilson score on shares.</p>";
  if (summary->failed > 0) {
    h << "<h2>Failed "
         "runs</h2><table><tr><th>run</th><th>step</th><th>rc</th><th>error</th></tr>";
    int shown = 0;
    for (const Run& r : runs) {
      if (r.status != "failed" || ++shown > 100) continue;
      h << "<tr><td class='l'>" << Html(r.plan["id"]) << "</td><td class='l'>"
        << Html(Text(r.result.value("failed_step", Json()))) << "</td><td>"
        << Html(Text(r.result.value("rc", Json()))) << "</td><td class='l'>"
        << Html(Text(r.result.value("error", Json()))) << "</td></tr>";
    }
    h << "</table>";
  }
  if (summary->diagnosed > 0) {
    auto pct = [](const Json& v) {
      return v.is_number() ? Fmt(100 * v.get<double>(), 3) + " %" : std::string("–");
    };
    h << "<h2>Diagnosis</h2><p>Top-1 " << pct(diagnosis["top1"]) << " ["
      << pct(diagnosis["top1_ci"][0]) << ", " << pct(diagnosis["top1_ci"][1])
      << "] and top-3 " << pct(diagnosis["top3"]) << " over " << summary->effect_runs
      << " logs with an injected effect; false alarms "
      << pct(diagnosis["false_alarm_rate"]) << " [" << pct(diagnosis["false_alarm_ci"][0])
      << ", " << pct(diagnosis["false_alarm_ci"][1]) << "] over " << summary->clean_runs
      << " clean logs.</p>";
    h << "<h3>Confusion matrix (rows: injected, columns: top-1 "
         "diagnosed)</h3><table><tr><th></th>";
    for (const std::string& c : col_labels) h << "<th>" << Html(c) << "</th>";
    h << "</tr>";
    for (const std::string& row : row_labels) {
      int total = 0;
      for (const std::string& c : col_labels) total += confusion[row][c];
      h << "<tr><th>" << Html(row) << "</th>";
      for (const std::string& c : col_labels) {
        const int n = confusion[row][c];
        const double share = total ? double(n) / total : 0;
        const bool right = c == row || (row == "none" && c == "clean");
        h << "<td style='background:rgba(" << (right ? "44,160,44," : "214,39,40,")
          << Fmt(share, 3) << ")'>" << (n ? std::to_string(n) : "") << "</td>";
      }
      h << "</tr>";
    }
    h << "</table><h3>Per effect</h3><table><tr><th>effect</th><th>runs</th><th>top-1 "
         "[CI]</th>"
         "<th>top-3</th><th>parameter rel. error (mean [CI])</th><th>within 10 %</th>"
         "<th>closure (mean)</th></tr>";
    for (const auto& [effect, j] : diagnosis["per_effect"].items()) {
      if (effect == "none") {
        h << "<tr><td class='l'>none (reported clean)</td><td>" << j["runs"]
          << "</td><td>" << pct(j["reported_clean"]) << " ["
          << pct(j["reported_clean_ci"][0]) << ", " << pct(j["reported_clean_ci"][1])
          << "]</td><td></td><td></td><td></td><td></td></tr>";
        continue;
      }
      const Json& pe = j["parameter_rel_error"];
      h << "<tr><td class='l'>" << Html(effect) << "</td><td>" << j["runs"] << "</td><td>"
        << pct(j["top1"]) << " [" << pct(j["top1_ci"][0]) << ", " << pct(j["top1_ci"][1])
        << "]</td><td>" << pct(j["top3"]) << "</td><td>" << pct(pe["mean"]) << " ["
        << pct(pe["ci_low"]) << ", " << pct(pe["ci_high"]) << "]</td><td>"
        << pct(j["parameter_within_10_percent"]) << "</td><td>"
        << Html(Text(j["closure"]["mean"])) << "</td></tr>";
    }
    h << "</table>";
  }
  if (!figure_names.empty()) {
    h << "<h2>Figures</h2><table><tr><th>figure</th><th>effect</th><th>scenario</"
         "th><th>config</th>"
         "<th>n</th><th>mean</th><th>95 % CI "
         "(t)</th><th>median</th><th>95 % CI "
         "(bootstrap)</th><th>p05</th><th>p95</th></tr>";
    for (const Json& j : figures_json) {
      h << "<tr><td class='l'>" << Html(j["figure"]) << "</td><td class='l'>"
        << Html(j["effect"]) << "</td><td class='l'>" << Html(j["scenario"])
        << "</td><td class='l'>" << Html(j["config"]) << "</td><td>" << j["n"]
        << "</td><td>" << Html(Text(j["mean"])) << "</td><td>[" << Html(Text(j["ci_low"]))
        << ", " << Html(Text(j["ci_high"])) << "]</td><td>" << Html(Text(j["median"]))
        << "</td><td>[" << Html(Text(j["median_ci_low"])) << ", "
        << Html(Text(j["median_ci_high"])) << "]</td><td>" << Html(Text(j["p05"]))
        << "</td><td>" << Html(Text(j["p95"])) << "</td></tr>";
    }
    h << "</table><h2>Distributions</h2><p>All ok runs; red line: mean, band: its 95 % t "
         "interval.</p>";
    for (const std::string& f : figure_names) {
      if (all_values[f].empty()) continue;
      h << "<div>" << Histogram(all_values[f], Describe(all_values[f]), f) << "</div>";
    }
  }
  if (!curves.empty()) {
    h << "<h2>Against the effect's parameter</h2><p>Mean per value (or bin) with its 95 "
         "% "
         "interval (t for figures, Wilson for top-1).</p>";
    for (const auto& [effect, qs] : curves)
      for (const auto& [q, pts] : qs) {
        std::vector<double> x, y, lo, hi;
        for (const auto& p : pts)
          x.push_back(p[0]), y.push_back(p[1]), lo.push_back(p[2]), hi.push_back(p[3]);
        h << "<div style='display:inline-block;margin:4px'><b>" << Html(effect) << ": "
          << Html(q) << "</b><br>" << PlotWithBars(x, y, lo, hi, effect + " parameter", q)
          << "</div>";
      }
  }
  h << "</body></html>\n";
  return write("report.html", h.str());
}

}  // namespace feeler::pipeline
