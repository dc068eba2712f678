// `feeler diagnose`: the sim-to-real gap of a log (tracker issue 15).
//
// Reads the log once (diagnosis::LoadLogData; a directory or a bag, never
// truth/), replays the model against it and ranks the candidate effects
// (diagnosis/diagnose.h), then writes into the output directory:
//   summary.json  the schema below;
//   report.md     the gap grid before and after the best candidate, the
//                 ranking with closure, whiteness and regressors per channel.
//
// summary.json (keys in this order):
//   log, setup, medium, model, folds, rows, replays, seconds,
//   significant_gap (bool), clean (bool, = !significant_gap),
//   ranking: [{effect, parameter (fitted value), sigma, closure (fraction of
//             the held-out gap closed), parameter_name, unit, model_value,
//             fold_values, heldout_gain, penalised_gain, gap_before, gap_after,
//             significant, channel_gap_before{…}, channel_gap_after{…},
//             components (vector candidates: [{name, value, sigma (null: not
//             observed), model_value, observable, fold_values}])}] best first,
//   channels: [{channel, rows, mean_z2, ljung_box_q, ljung_box_threshold, white,
//              correlations{regressor: r}, correlated[regressor…]}],
//   cells: [{channel, regime, band_hz [lo, hi], dof, excess, z, significant,
//            excess_after}] (the grid; after = with the best candidate),
//   significant_cells, significant_cells_after, cell_z_threshold,
//   bode (bench logs: omega_rad_s, measured_db, model_db, selected_db,
//         measured_deg, model_deg, selected_deg, coherence; BodeOverlay).
// report.html also draws the Bode overlay (inline SVG) on bench logs.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/diagnosis/diagnose.h"
#include "feeler/io/log_source.h"

namespace feeler::pipeline {

struct DiagnoseLogOptions {
  std::string log;         ///< A log directory or a .bag file.
  std::string output_dir;  ///< Created if missing.
  io::BagTopics topics;
  config::SystemConfig config;    ///< The log's config (decoding, noise).
  std::string model = "default";  ///< default | nominal | a system config file.
  diagnosis::DiagnoseOptions diagnose;
};

/// Bench logs: the frequency response θ → Γ of the log, of the model's
/// replay and of the replay with the selected effects, each estimated by
/// ident::EstimateFrf (Welch H1) from the measured θ on the haptic frames
/// resampled uniformly (ident::ResampleUniform). Empty: not a bench log, or
/// no estimate (too short, no excitation).
struct BodeOverlay {
  std::vector<double> omega_rad_s;
  std::vector<double> measured_db, model_db, selected_db;  ///< 20 log10 |H| (N·m/rad).
  std::vector<double> measured_deg, model_deg, selected_deg;
  std::vector<double> coherence;  ///< Of the measured estimate.
};

struct DiagnoseLogSummary {
  std::string model_name;
  BodeOverlay bode;
  diagnosis::LogData data;  ///< Its frames are cleared after the run.
  diagnosis::DiagnosisResult result;
  std::string error;
  /// One screen: the verdict, the top candidates, the significant cells.
  std::string BriefReport() const;
};

/// The model config for `model`: "default" the config itself, "nominal" its
/// effect switches as SYSTEM.md §6 (config::ModelEffects::Nominal(), the
/// stiffness scale kept), else a system config file. False with an error.
bool ResolveModel(const config::SystemConfig& config, const std::string& model,
                  config::SystemConfig* out, std::string* error);

bool DiagnoseLog(const DiagnoseLogOptions& options, DiagnoseLogSummary* summary);

/// The Markdown report written as report.md.
std::string DiagnosisReport(const DiagnoseLogSummary& summary);

}  // namespace feeler::pipeline
