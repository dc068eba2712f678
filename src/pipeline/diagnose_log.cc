#include "feeler/pipeline/diagnose_log.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "feeler/common/error.h"
#include "feeler/config/yaml_config.h"

namespace feeler::pipeline {
namespace {

namespace fs = std::filesystem;
using diagnosis::ChannelName;
using diagnosis::RegimeName;
using diagnosis::RegressorName;

std::string Fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

std::string BandName(const diagnosis::GapCell& c) {
  if (c.band < 0) return "all";
  return Fmt("%.3g", c.band_low_hz) + "–" + Fmt("%.3g", c.band_high_hz) + " Hz";
}

nlohmann::ordered_json FitJson(const diagnosis::EffectFit& f) {
  nlohmann::ordered_json e;
  e["effect"] = f.effect;
  e["parameter"] = f.value;
  e["sigma"] = f.sigma;
  e["closure"] = f.closure;
  e["parameter_name"] = f.parameter;
  e["unit"] = f.unit;
  e["model_value"] = f.model_value;
  e["fold_values"] = f.fold_values;
  e["heldout_gain"] = f.heldout_gain;
  e["penalised_gain"] = f.penalised_gain;
  e["gap_before"] = f.gap_before;
  e["gap_after"] = f.gap_after;
  e["significant"] = f.significant;
  e["confounded_with"] = f.confounded_with;
  for (int c = 0; c < diagnosis::kNumChannels; ++c) {
    e["channel_gap_before"][ChannelName(c)] = f.channel_gap_before[c];
    e["channel_gap_after"][ChannelName(c)] = f.channel_gap_after[c];
  }
  return e;
}

nlohmann::ordered_json SummaryJson(const DiagnoseLogOptions& o,
                                   const DiagnoseLogSummary& s) {
  const diagnosis::DiagnosisResult& r = s.result;
  nlohmann::ordered_json j;
  j["log"] = o.log;
  j["setup"] = s.data.info.setup;
  j["medium"] = s.data.info.medium;
  j["model"] = s.model_name;
  j["folds"] = o.diagnose.folds;
  j["rows"] = r.rows;
  j["replays"] = r.replays;
  j["seconds"] = r.seconds;
  j["significant_gap"] = r.significant_gap;
  j["clean"] = !r.significant_gap;
  nlohmann::ordered_json& rank = j["ranking"];
  rank = nlohmann::ordered_json::array();
  for (const diagnosis::EffectFit& f : r.ranking) rank.push_back(FitJson(f));
  // Forward selection: each effect on top of those before it (its gain, gap
  // and closure against the model with the effects before it).
  nlohmann::ordered_json& sel = j["selected"];
  sel = nlohmann::ordered_json::array();
  for (const diagnosis::EffectFit& f : r.selected) sel.push_back(FitJson(f));
  // What the selected effects leave: the cells still significant.
  nlohmann::ordered_json& un = j["unexplained"];
  un = nlohmann::ordered_json::array();
  for (const diagnosis::GapCell& c : r.after.cells)
    if (c.significant)
      un.push_back({{"channel", ChannelName(c.channel)},
                    {"regime", RegimeName(c.regime)},
                    {"band_hz", {c.band_low_hz, c.band_high_hz}},
                    {"excess", c.excess}});
  nlohmann::ordered_json& ch = j["channels"];
  ch = nlohmann::ordered_json::array();
  for (const diagnosis::ChannelStats& c : r.before.channels) {
    nlohmann::ordered_json e;
    e["channel"] = ChannelName(c.channel);
    e["rows"] = c.rows;
    e["mean_z2"] = c.mean_z2;
    e["noise_scale"] = r.noise_scale[c.channel];
    e["ljung_box_q"] = c.ljung_box_q;
    e["ljung_box_threshold"] = c.ljung_box_threshold;
    e["white"] = c.white;
    e["correlations"] = nlohmann::ordered_json::object();
    e["correlated"] = nlohmann::ordered_json::array();
    for (int k = 0; k < diagnosis::kNumRegressors; ++k) {
      e["correlations"][RegressorName(k)] = c.correlation[k];
      if (c.correlated[k]) e["correlated"].push_back(RegressorName(k));
    }
    ch.push_back(e);
  }
  nlohmann::ordered_json& cells = j["cells"];
  cells = nlohmann::ordered_json::array();
  for (size_t i = 0; i < r.before.cells.size(); ++i) {
    const diagnosis::GapCell& c = r.before.cells[i];
    nlohmann::ordered_json e;
    e["channel"] = ChannelName(c.channel);
    e["regime"] = RegimeName(c.regime);
    e["band_hz"] = {c.band_low_hz, c.band_high_hz};
    e["dof"] = c.dof;
    e["excess"] = c.excess;
    e["z"] = c.z;
    e["significant"] = c.significant;
    const bool same = i < r.after.cells.size() && r.after.cells[i].channel == c.channel &&
                      r.after.cells[i].regime == c.regime &&
                      r.after.cells[i].band == c.band;
    e["excess_after"] = same ? r.after.cells[i].excess : NAN;
    cells.push_back(e);
  }
  j["significant_cells"] = r.before.significant_cells;
  j["significant_cells_after"] = r.after.significant_cells;
  j["cell_z_threshold"] = r.before.z_threshold;
  return j;
}

std::string HtmlEscape(const std::string& text) {
  std::string out;
  for (char ch : text) {
    if (ch == '<')
      out += "&lt;";
    else if (ch == '>')
      out += "&gt;";
    else if (ch == '&')
      out += "&amp;";
    else
      out += ch;
  }
  return out;
}

// A cell's colour: white at no excess, red at an excess of 4 or more
// (log scale); significant cells framed.
std::string HeatColour(double excess) {
  const double x =
      std::clamp(std::log1p(std::max(0.0, excess)) / std::log1p(4.0), 0.0, 1.0);
  const int g = static_cast<int>(std::lround(255 * (1.0 - 0.8 * x)));
  char buf[32];
  std::snprintf(buf, sizeof buf, "#ff%02x%02x", g, g);
  return buf;
}

// The gap grid as a heat map: rows channel × regime, columns bands.
void HeatMap(const diagnosis::GapGrid& grid, const std::string& title,
             std::ostringstream* h) {
  std::vector<std::pair<int, int>> bands;  // (band, index of a cell with it)
  for (size_t i = 0; i < grid.cells.size(); ++i) {
    const int b = grid.cells[i].band;
    bool seen = false;
    for (const auto& p : bands) seen = seen || p.first == b;
    if (!seen) bands.emplace_back(b, static_cast<int>(i));
  }
  std::sort(bands.begin(), bands.end());
  *h << "<h3>" << title << "</h3><table class=heat><tr><th>channel</th><th>regime</th>";
  for (const auto& b : bands) *h << "<th>" << BandName(grid.cells[b.second]) << "</th>";
  *h << "</tr>\n";
  for (int c = 0; c < diagnosis::kNumChannels; ++c)
    for (int r = 0; r < diagnosis::kNumRegimes; ++r) {
      bool any = false;
      for (const diagnosis::GapCell& g : grid.cells)
        any = any || (g.channel == c && g.regime == r && g.dof > 0);
      if (!any) continue;
      *h << "<tr><td>" << ChannelName(c) << "</td><td>" << RegimeName(r) << "</td>";
      for (const auto& b : bands) {
        const diagnosis::GapCell* cell = nullptr;
        for (const diagnosis::GapCell& g : grid.cells)
          if (g.channel == c && g.regime == r && g.band == b.first) cell = &g;
        if (!cell || cell->dof == 0) {
          *h << "<td></td>";
          continue;
        }
        *h << "<td style=\"background:" << HeatColour(cell->excess)
           << (cell->significant ? ";outline:2px solid #000" : "") << "\" title=\"ν "
           << cell->dof << ", z " << Fmt("%.2f", cell->z) << "\">"
           << Fmt("%.2f", cell->excess) << "</td>";
      }
      *h << "</tr>\n";
    }
  *h << "</table>\n";
}

std::string DiagnosisHtml(const DiagnoseLogSummary& summary) {
  const diagnosis::DiagnosisResult& r = summary.result;
  std::ostringstream h;
  h << "<!doctype html><html><head><meta charset=utf-8><title>Gap diagnosis</title>"
       "<style>body{font-family:sans-serif;max-width:1100px;margin:auto}"
       "table{border-collapse:collapse;margin:8px 0}td,th{border:1px solid #ccc;"
       "padding:3px 6px;font-size:13px;text-align:right}"
       ".bar{background:#48c;height:12px;display:inline-block}</style></head><body>"
       "<h1>Gap diagnosis</h1><pre>"
    << HtmlEscape(summary.BriefReport()) << "</pre>";
  h << "<h2>Ranked effects</h2><p>Held out over the folds; closure: the share of "
       "the held-out gap (energy beyond the noise) removed.</p><table><tr><th>#</th>"
       "<th>effect</th><th>value ± σ</th><th>model</th><th>penalised gain</th>"
       "<th>closure</th><th></th><th>confounded with</th></tr>\n";
  for (size_t i = 0; i < r.ranking.size(); ++i) {
    const diagnosis::EffectFit& f = r.ranking[i];
    std::string conf;
    for (const std::string& e : f.confounded_with) conf += (conf.empty() ? "" : ", ") + e;
    const double width = 200.0 * std::clamp(f.closure, 0.0, 1.0);
    h << "<tr><td>" << i + 1 << "</td><td>" << f.effect << (f.significant ? " ★" : "")
      << "</td><td>" << Fmt("%.5g", f.value) << " ± " << Fmt("%.2g", f.sigma) << " "
      << HtmlEscape(f.unit) << "</td><td>" << Fmt("%.4g", f.model_value) << "</td><td>"
      << Fmt("%.1f", f.penalised_gain) << "</td><td>" << Fmt("%.1f", 100.0 * f.closure)
      << " %</td><td style=\"text-align:left\"><span class=bar style=\"width:"
      << Fmt("%.0f", width) << "px\"></span></td><td>" << conf << "</td></tr>\n";
  }
  h << "</table>";
  if (!r.selected.empty()) {
    h << "<h2>Forward selection</h2><table><tr><th>step</th><th>effect</th><th>value</th>"
         "<th>penalised gain</th><th>closure of what was left</th></tr>\n";
    for (size_t i = 0; i < r.selected.size(); ++i)
      h << "<tr><td>" << i + 1 << "</td><td>" << r.selected[i].effect << "</td><td>"
        << Fmt("%.5g", r.selected[i].value) << " " << HtmlEscape(r.selected[i].unit)
        << "</td><td>" << Fmt("%.1f", r.selected[i].penalised_gain) << "</td><td>"
        << Fmt("%.1f", 100.0 * r.selected[i].closure) << " %</td></tr>\n";
    h << "</table>";
  }
  h << "<h2>Gap grid</h2><p>Excess energy over the noise (E/ν − 1) per cell; framed: "
       "significant.</p>";
  HeatMap(r.before, "Model", &h);
  if (!r.selected.empty()) HeatMap(r.after, "With the selected effects", &h);
  h << "</body></html>\n";
  return h.str();
}

}  // namespace

bool ResolveModel(const config::SystemConfig& config, const std::string& model,
                  config::SystemConfig* out, std::string* error) {
  if (model == "default" || model.empty()) {
    *out = config;
    return true;
  }
  if (model == "nominal") {
    *out = config;
    const config::EffectSwitch stiffness = config.model.stiffness_scale;
    out->model = config::ModelEffects::Nominal();
    out->model.stiffness_scale = stiffness;
    return true;
  }
  if (!fs::is_regular_file(model))
    return common::Fail(
        error, "--model: '" + model + "' is neither nominal, default nor a config file");
  return config::LoadSystemConfig(model, out, error);
}

std::string DiagnoseLogSummary::BriefReport() const {
  std::ostringstream s;
  const diagnosis::DiagnosisResult& r = result;
  s << "log: " << data.path << " (" << data.info.setup << ", " << data.info.medium
    << "), model " << model_name << ", " << r.rows << " residual rows, " << r.replays
    << " replays in " << Fmt("%.1f", r.seconds) << " s\n";
  s << (r.significant_gap ? "significant gap" : "clean: no significant gap") << " ("
    << r.before.significant_cells << " significant cells)\n";
  for (const diagnosis::ChannelStats& c : r.before.channels)
    if (c.rows > 0)
      s << "  " << ChannelName(c.channel) << ": " << c.rows << " rows, mean z² "
        << Fmt("%.3g", c.mean_z2) << (c.white ? ", white" : ", not white")
        << (r.noise_scale[c.channel] != 1.0
                ? ", noise floor " + Fmt("%.3g", r.noise_scale[c.channel]) +
                      " × configured σ"
                : std::string())
        << "\n";
  if (!r.selected.empty()) {
    s << "selected:";
    for (const diagnosis::EffectFit& f : r.selected)
      s << " " << f.effect << " = " << Fmt("%.5g", f.value) << " " << f.unit;
    s << "; " << r.after.significant_cells << " cells left significant\n";
  }
  s << "ranking (held-out, " << r.ranking.size() << " candidates):\n";
  for (size_t i = 0; i < r.ranking.size() && i < 4; ++i) {
    const diagnosis::EffectFit& f = r.ranking[i];
    s << "  " << i + 1 << ". " << f.effect << " " << f.parameter << " = "
      << Fmt("%.5g", f.value) << " ± " << Fmt("%.2g", f.sigma) << " " << f.unit
      << " (model " << Fmt("%.4g", f.model_value) << "), closure "
      << Fmt("%.1f", 100.0 * f.closure) << " %, gain " << Fmt("%.1f", f.penalised_gain)
      << (f.significant ? "" : " (not significant)");
    for (const std::string& other : f.confounded_with) s << ", confounded with " << other;
    s << "\n";
  }
  return s.str();
}

std::string DiagnosisReport(const DiagnoseLogSummary& summary) {
  const diagnosis::DiagnosisResult& r = summary.result;
  std::ostringstream s;
  s << "# Gap diagnosis\n\n```\n" << summary.BriefReport() << "```\n\n";
  s << "## Ranking\n\nHeld-out over the folds; gain in −2 log-likelihood, penalised by "
       "ln N; "
       "closure = share of the held-out gap (energy beyond the noise) removed.\n\n";
  s << "| # | effect | parameter | value ± σ | model | gain | closure | |\n"
       "|---|---|---|---|---|---|---|---|\n";
  for (size_t i = 0; i < r.ranking.size(); ++i) {
    const diagnosis::EffectFit& f = r.ranking[i];
    const int bar = std::clamp(static_cast<int>(std::lround(20.0 * f.closure)), 0, 20);
    s << "| " << i + 1 << " | " << f.effect << " | " << f.parameter << " (" << f.unit
      << ") | " << Fmt("%.5g", f.value) << " ± " << Fmt("%.2g", f.sigma) << " | "
      << Fmt("%.4g", f.model_value) << " | " << Fmt("%.1f", f.penalised_gain) << " | "
      << Fmt("%.1f", 100.0 * f.closure) << " % | `" << std::string(bar, '#')
      << std::string(20 - bar, '.') << "` |\n";
  }
  s << "\n## Channels\n\n| channel | rows | mean z² | Ljung–Box Q (99 % bound) | "
       "correlated with |\n|---|---|---|---|---|\n";
  for (const diagnosis::ChannelStats& c : r.before.channels) {
    std::string corr;
    for (int k = 0; k < diagnosis::kNumRegressors; ++k)
      if (c.correlated[k])
        corr += (corr.empty() ? "" : ", ") + std::string(RegressorName(k)) + " (" +
                Fmt("%.2f", c.correlation[k]) + ")";
    s << "| " << ChannelName(c.channel) << " | " << c.rows << " | "
      << Fmt("%.3g", c.mean_z2) << " | " << Fmt("%.1f", c.ljung_box_q) << " ("
      << Fmt("%.1f", c.ljung_box_threshold) << ") | " << corr << " |\n";
  }
  s << "\n## Gap grid\n\nExcess energy over the noise (E/ν − 1) per cell, before → after "
       "the "
       "best candidate; ★ significant (z > "
    << Fmt("%.2f", r.before.z_threshold) << ", excess > min_excess).\n\n";
  s << "| channel | regime | band | ν | excess before | after "
       "|\n|---|---|---|---|---|---|\n";
  for (size_t i = 0; i < r.before.cells.size(); ++i) {
    const diagnosis::GapCell& c = r.before.cells[i];
    if (c.dof < 4) continue;
    const double after = i < r.after.cells.size() ? r.after.cells[i].excess : NAN;
    s << "| " << ChannelName(c.channel) << " | " << RegimeName(c.regime) << " | "
      << BandName(c) << " | " << c.dof << " | " << Fmt("%.3g", c.excess)
      << (c.significant ? " ★" : "") << " | " << Fmt("%.3g", after) << " |\n";
  }
  return s.str();
}

bool DiagnoseLog(const DiagnoseLogOptions& o, DiagnoseLogSummary* summary) {
  *summary = DiagnoseLogSummary();
  summary->model_name = o.model.empty() ? "default" : o.model;
  config::SystemConfig model;
  if (!ResolveModel(o.config, o.model, &model, &summary->error)) return false;
  if (!diagnosis::LoadLogData(o.log, o.topics, o.config, &summary->data, &summary->error))
    return false;
  diagnosis::DiagnoseOptions dopt = o.diagnose;
  const diagnosis::ReplayOptions from_config =
      diagnosis::ReplayOptions::FromConfig(model);
  dopt.replay.moment_model_std_N_m = from_config.moment_model_std_N_m;
  dopt.replay.moment_model_rel_std = from_config.moment_model_rel_std;
  if (!diagnosis::Diagnose(summary->data, model, dopt, &summary->result, &summary->error))
    return false;
  summary->data.haptic.clear();
  summary->data.commands.clear();
  summary->data.mocap.clear();
  std::error_code ec;
  fs::create_directories(o.output_dir, ec);
  std::ofstream js(o.output_dir + "/summary.json");
  js << SummaryJson(o, *summary)
            .dump(2, ' ', false, nlohmann::ordered_json::error_handler_t::replace)
     << "\n";
  std::ofstream md(o.output_dir + "/report.md");
  md << DiagnosisReport(*summary);
  // The model's residuals row by row (spectra, plots): channel, t_s, z, regimes.
  std::ofstream rs(o.output_dir + "/residuals.csv");
  rs << "channel,t_s,z,regimes\n";
  for (int c = 0; c < diagnosis::kNumChannels; ++c)
    for (const diagnosis::ResidualRow& row : summary->result.baseline.channels[c])
      rs << ChannelName(c) << "," << Fmt("%.6f", row.t_s) << "," << Fmt("%.5g", row.z)
         << "," << static_cast<int>(row.regimes) << "\n";
  std::ofstream html(o.output_dir + "/report.html");
  html << DiagnosisHtml(*summary);
  if (!js || !md || !rs || !html)
    return common::Fail(&summary->error, o.output_dir + ": cannot write the outputs");
  return true;
}

}  // namespace feeler::pipeline
