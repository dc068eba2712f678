#include "feeler/pipeline/diagnose_log.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "diagnosis/svg_plot.h"
#include "feeler/common/error.h"
#include "feeler/config/yaml_config.h"
#include "feeler/ident/frf.h"
#include "feeler/ident/resample.h"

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

// "value ± σ": a vector candidate as (x, y, z) ± (σx, σy, σz), "n/o" for a
// component the log does not observe.
// The cell of `grid` at c's channel, regime and band (the after grid's cells
// are not those of the grid before one for one: a regime or band with no
// rows in one of them has no cell there); null: none.
const diagnosis::GapCell* SameCell(const diagnosis::GapGrid& grid,
                                   const diagnosis::GapCell& c) {
  for (const diagnosis::GapCell& a : grid.cells)
    if (a.channel == c.channel && a.regime == c.regime && a.band == c.band) return &a;
  return nullptr;
}

std::string ValueText(const diagnosis::EffectFit& f) {
  if (f.component_values.empty())
    return Fmt("%.5g", f.value) + " ± " + Fmt("%.2g", f.sigma);
  std::string v = "(", e = "(";
  for (size_t i = 0; i < f.component_values.size(); ++i) {
    v += (i ? ", " : "") + Fmt("%.4g", f.component_values[i]);
    e += (i ? ", " : "") +
         (f.component_observable[i] ? Fmt("%.2g", f.component_sigmas[i]) : "n/o");
  }
  return v + ") ± " + e + ")";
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
  e["penalty"] = f.penalty;
  e["gap_before"] = f.gap_before;
  e["gap_after"] = f.gap_after;
  // The closure above counts the channels the candidate moves; these, every
  // channel.
  e["closure_channels"] = nlohmann::ordered_json::array();
  for (int c = 0; c < diagnosis::kNumChannels; ++c)
    if (c < static_cast<int>(f.channel_counted.size()) && f.channel_counted[c])
      e["closure_channels"].push_back(ChannelName(c));
  e["closure_all"] = f.closure_all;
  e["gap_before_all"] = f.gap_before_all;
  e["gap_after_all"] = f.gap_after_all;
  e["significant"] = f.significant;
  e["confounded_with"] = f.confounded_with;
  // A vector candidate: each component (sigma null where not observed).
  if (!f.component_values.empty()) {
    nlohmann::ordered_json& comps = e["components"];
    comps = nlohmann::ordered_json::array();
    for (size_t i = 0; i < f.component_values.size(); ++i)
      comps.push_back({{"name", f.component_names[i]},
                       {"value", f.component_values[i]},
                       {"sigma", f.component_observable[i]
                                     ? nlohmann::ordered_json(f.component_sigmas[i])
                                     : nlohmann::ordered_json()},
                       {"model_value", f.component_model_values[i]},
                       {"observable", static_cast<bool>(f.component_observable[i])},
                       {"fold_values", f.component_fold_values[i]}});
  }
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
  if (!r.baseline.warnings.empty()) j["warnings"] = r.baseline.warnings;
  // Candidates asked for that the log cannot show (not fitted), and why.
  if (!r.not_observable.empty()) {
    nlohmann::ordered_json& no = j["not_observable"];
    no = nlohmann::ordered_json::array();
    for (const diagnosis::DiagnosisResult::NotObservable& e : r.not_observable)
      no.push_back({{"effect", e.effect}, {"reason", e.reason}});
  }
  nlohmann::ordered_json& rank = j["ranking"];
  rank = nlohmann::ordered_json::array();
  for (const diagnosis::EffectFit& f : r.ranking) rank.push_back(FitJson(f));
  // Forward selection: each effect on top of those before it (its gain, gap
  // and closure against the model with the effects before it).
  nlohmann::ordered_json& sel = j["selected"];
  sel = nlohmann::ordered_json::array();
  for (const diagnosis::EffectFit& f : r.selected) sel.push_back(FitJson(f));
  j["penalty_per_parameter"] = r.penalty_per_parameter;
  // Candidates scored at given values (--evaluate), not fitted.
  if (!o.diagnose.evaluate.empty()) {
    nlohmann::ordered_json& ev = j["evaluated"];
    ev = nlohmann::ordered_json::array();
    for (const diagnosis::EffectFit& f : r.evaluated) ev.push_back(FitJson(f));
  }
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
    e["dof_effective"] = c.dof_effective;
    e["excess"] = c.excess;
    e["z"] = c.z;
    e["significant"] = c.significant;
    const diagnosis::GapCell* after = SameCell(r.after, c);
    e["excess_after"] = after ? after->excess : NAN;
    cells.push_back(e);
  }
  j["significant_cells"] = r.before.significant_cells;
  j["significant_cells_after"] = r.after.significant_cells;
  j["cell_z_threshold"] = r.before.z_threshold;
  if (!s.bode.omega_rad_s.empty())
    j["bode"] = {
        {"omega_rad_s", s.bode.omega_rad_s},   {"measured_db", s.bode.measured_db},
        {"model_db", s.bode.model_db},         {"selected_db", s.bode.selected_db},
        {"measured_deg", s.bode.measured_deg}, {"model_deg", s.bode.model_deg},
        {"selected_deg", s.bode.selected_deg}, {"coherence", s.bode.coherence}};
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

// Bench logs: θ → Γ measured and replayed (ident's Welch estimate on the
// uniformly resampled frames). False leaves `bode` empty.
bool ComputeBode(const diagnosis::LogData& data, const diagnosis::DiagnosisResult& r,
                 BodeOverlay* bode) {
  *bode = BodeOverlay();
  const size_t n = data.haptic.size();
  if (!data.bench || n < 64 || r.baseline.moment_pred.size() != n ||
      r.moment_after.size() != n)
    return false;
  std::vector<int64_t> stamps(n);
  std::vector<double> theta(n), gamma(n);
  for (size_t i = 0; i < n; ++i) {
    stamps[i] = data.haptic[i].stamp_ns;
    theta[i] = data.haptic[i].theta1;
    gamma[i] = data.haptic[i].gamma();
  }
  // A prediction where the replay made one, interpolated across the rest.
  auto filled = [&](const std::vector<double>& pred) {
    std::vector<int64_t> t;
    std::vector<double> v;
    for (size_t i = 0; i < n; ++i)
      if (std::isfinite(pred[i]) && (t.empty() || stamps[i] > t.back())) {
        t.push_back(stamps[i]);
        v.push_back(pred[i]);
      }
    if (t.size() < 2) return std::vector<double>();
    return ident::InterpolateAt(t, v, stamps, ident::Interpolation::kLinear);
  };
  const std::vector<double> before = filled(r.baseline.moment_pred);
  const std::vector<double> after = filled(r.moment_after);
  if (before.size() != n || after.size() != n) return false;
  ident::UniformSignal u;
  std::string error;
  if (!ident::ResampleUniform(stamps, {&theta, &gamma, &before, &after},
                              ident::ResampleOptions(), &u, &error))
    return false;
  ident::FrfOptions fo;
  fo.segment_length = std::min<size_t>(512, u.size() / 4);
  if (fo.segment_length < 16) return false;
  ident::FrequencyResponse fm, fb, fa;
  if (!ident::EstimateFrf(u.channels[0], u.channels[1], u.rate_hz, fo, &fm, &error) ||
      !ident::EstimateFrf(u.channels[0], u.channels[2], u.rate_hz, fo, &fb, &error) ||
      !ident::EstimateFrf(u.channels[0], u.channels[3], u.rate_hz, fo, &fa, &error) ||
      fm.points.size() != fb.points.size() || fm.points.size() != fa.points.size())
    return false;
  constexpr double kDeg = 57.29577951308232;
  for (size_t k = 0; k < fm.points.size(); ++k) {
    bode->omega_rad_s.push_back(fm.points[k].omega_rad_s);
    bode->measured_db.push_back(20.0 *
                                std::log10(std::max(1e-12, fm.points[k].magnitude)));
    bode->model_db.push_back(20.0 * std::log10(std::max(1e-12, fb.points[k].magnitude)));
    bode->selected_db.push_back(20.0 *
                                std::log10(std::max(1e-12, fa.points[k].magnitude)));
    bode->measured_deg.push_back(kDeg * fm.points[k].phase_rad);
    bode->model_deg.push_back(kDeg * fb.points[k].phase_rad);
    bode->selected_deg.push_back(kDeg * fa.points[k].phase_rad);
    bode->coherence.push_back(fm.points[k].coherence);
  }
  return !bode->omega_rad_s.empty();
}

// One inline SVG panel: the series against log10 f.
void SvgPanel(
    const std::vector<double>& f_hz,
    const std::vector<std::pair<const std::vector<double>*, std::string>>& series,
    const std::string& y_label, std::ostringstream* h) {
  diagnosis::LogFrequencyPlot plot;  // 720 × 220 px
  const double L = plot.left, T = plot.top, H = plot.height, B = plot.bottom;
  double lo = 1e300, hi = -1e300;
  for (const auto& s : series)
    for (double v : *s.first) {
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  if (!(hi > lo)) hi = lo + 1.0;
  const double pad = 0.05 * (hi - lo);
  lo -= pad;
  hi += pad;
  plot.log_f0 = std::log10(f_hz.front());
  plot.log_f1 = std::log10(f_hz.back());
  plot.lo = lo;
  plot.hi = hi;
  auto X = [&](double f) { return plot.X(f); };
  auto Y = [&](double v) { return plot.Y(v); };
  plot.Open(h);
  for (int k = 0; k <= 4; ++k) {
    const double v = lo + (hi - lo) * k / 4.0;
    *h << "<text x=" << L - 4 << " y=" << Fmt("%.1f", Y(v) + 4) << " text-anchor=end>"
       << Fmt("%.3g", v) << "</text>";
  }
  *h << "<text x=12 y=" << (T + H - B) / 2 << " transform=\"rotate(-90 12 "
     << (T + H - B) / 2 << ")\" text-anchor=middle>" << y_label << "</text>";
  for (const auto& s : series) {
    *h << "<polyline fill=none " << s.second << " points=\"";
    for (size_t k = 0; k < f_hz.size(); ++k)
      *h << Fmt("%.1f", X(f_hz[k])) << "," << Fmt("%.1f", Y((*s.first)[k])) << " ";
    *h << "\" />";
  }
  *h << "</svg>\n";
}

void BodeSvg(const BodeOverlay& b, std::ostringstream* h) {
  if (b.omega_rad_s.size() < 2) return;
  std::vector<double> f(b.omega_rad_s.size());
  for (size_t k = 0; k < f.size(); ++k) f[k] = b.omega_rad_s[k] / 6.283185307179586;
  *h << "<h2>Bode overlay (θ → Γ)</h2><p>Welch estimate (ident) of the measured "
        "frequency response (black), of the model's replay (blue, dashed) and of the "
        "replay with the selected effects (red), all from the measured θ.</p>";
  const std::string meas = "stroke=#000 stroke-width=1.5";
  const std::string model = "stroke=#36c stroke-width=1.2 stroke-dasharray=\"5,3\"";
  const std::string sel = "stroke=#c33 stroke-width=1.2";
  SvgPanel(f, {{&b.measured_db, meas}, {&b.model_db, model}, {&b.selected_db, sel}},
           "|Γ/θ| (dB N·m/rad)", h);
  SvgPanel(f, {{&b.measured_deg, meas}, {&b.model_deg, model}, {&b.selected_deg, sel}},
           "phase (°)", h);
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
      << "</td><td>" << ValueText(f) << " " << HtmlEscape(f.unit) << "</td><td>"
      << Fmt("%.4g", f.model_value) << "</td><td>" << Fmt("%.1f", f.penalised_gain)
      << "</td><td>" << Fmt("%.1f", 100.0 * f.closure)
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
  h << diagnosis::ResidualSpectraHtml(r.spectra);
  BodeSvg(summary.bode, &h);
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
  for (const std::string& w : r.baseline.warnings) s << "warning: " << w << "\n";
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
      s << " " << f.effect << " = " << ValueText(f) << " " << f.unit;
    s << "; " << r.after.significant_cells << " cells left significant\n";
  }
  s << "ranking (held-out, " << r.ranking.size() << " candidates):\n";
  for (size_t i = 0; i < r.ranking.size() && i < 4; ++i) {
    const diagnosis::EffectFit& f = r.ranking[i];
    s << "  " << i + 1 << ". " << f.effect << " " << f.parameter << " = " << ValueText(f)
      << " " << f.unit << " (model " << Fmt("%.4g", f.model_value) << "), closure "
      << Fmt("%.1f", 100.0 * f.closure) << " %, gain " << Fmt("%.1f", f.penalised_gain)
      << (f.significant ? "" : " (not significant)");
    for (const std::string& other : f.confounded_with) s << ", confounded with " << other;
    s << "\n";
  }
  for (const diagnosis::DiagnosisResult::NotObservable& e : r.not_observable)
    s << "  " << e.effect << ": " << e.reason << "\n";
  for (const diagnosis::EffectFit& f : r.evaluated) {
    std::string v = Fmt("%.5g", f.value);
    if (!f.component_values.empty()) {
      v = "(";
      for (size_t i = 0; i < f.component_values.size(); ++i)
        v += (i ? ", " : "") + Fmt("%.4g", f.component_values[i]);
      v += ")";
    }
    s << "evaluated: " << f.effect << " = " << v << " " << f.unit << ": held-out gain "
      << Fmt("%.1f", f.heldout_gain) << " against a penalty of " << Fmt("%.1f", f.penalty)
      << ", closure " << Fmt("%.1f", 100.0 * f.closure) << " %"
      << (f.significant ? ", significant" : ", not significant") << "\n";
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
      << ") | " << ValueText(f) << " | " << Fmt("%.4g", f.model_value) << " | "
      << Fmt("%.1f", f.penalised_gain) << " | " << Fmt("%.1f", 100.0 * f.closure)
      << " % | `" << std::string(bar, '#') << std::string(20 - bar, '.') << "` |\n";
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
  s << "\n## Gap grid\n\nExcess energy over the noise (E/(n e) − 1: n coefficients, e "
       "their "
       "expected energy under the model) per cell, before → after the best candidate; ν "
       "the effective degrees of freedom of the test; ★ significant (z > "
    << Fmt("%.2f", r.before.z_threshold) << ", excess > min_excess).\n\n";
  s << "| channel | regime | band | n | ν | excess before | after "
       "|\n|---|---|---|---|---|---|---|\n";
  for (size_t i = 0; i < r.before.cells.size(); ++i) {
    const diagnosis::GapCell& c = r.before.cells[i];
    if (c.dof_effective < 4) continue;  // the significance rule's own bound
    const diagnosis::GapCell* a = SameCell(r.after, c);
    const double after = a ? a->excess : NAN;
    s << "| " << ChannelName(c.channel) << " | " << RegimeName(c.regime) << " | "
      << BandName(c) << " | " << c.dof << " | " << Fmt("%.1f", c.dof_effective) << " | "
      << Fmt("%.3g", c.excess) << (c.significant ? " ★" : "") << " | "
      << Fmt("%.3g", after) << " |\n";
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
  ComputeBode(summary->data, summary->result, &summary->bode);
  summary->data.haptic.clear();
  summary->data.commands.clear();
  summary->data.mocap.clear();
  summary->data.imu.clear();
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
