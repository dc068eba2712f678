// Which effect causes the gap and how far it shrinks once added (tracker
// issue 15, steps 3 and 4).
//
// Noise: the likelihood (gains) and the cells use the configured σ, which
// holds the free-rod model's allowance (contact.free_model_*) besides the
// FT's noise. The gap, the energy beyond the noise, is measured against the
// noise floor the log itself shows in the moment channel's finest octave (at
// most the configured σ): an effect below the allowance still leaves a gap
// to close. The other channels keep the configured σ as their floor (the
// encoder's quantisation error is correlated from frame to frame on a slow
// sweep; a tap's contact points share its pose error).
//
// For every candidate of the catalogue (the ids of SYSTEM.md §10 whose
// parameter the replay can take, replay.h), its parameter is varied from the
// model's value over a coarse grid and then a fine grid around the best
// coarse value; each value is one replay. The log is cut into K blocks of
// equal duration; per channel the cost of a block is its row count under the
// model times the mean z² of its rows (so that rows that come and go with the
// parameter, contact frames, do not move the cost by their number). For each
// block k the parameter is fitted on the other blocks (parabola through the
// three best fine values) and the cost of block k is read at that value
// (quadratic interpolation). Each channel's cost and rows are divided by its
// residual's integrated autocorrelation time τ under the model (a
// quasi-likelihood: correlated rows are not independent evidence):
//   held-out gain  Δ = Σ_k J_k(model) − J_k(p̂_{−k})      (−2 log-likelihood)
//   penalised gain Δ − ln N_eff                          (BIC, one parameter)
//   gap            G = Σ_channels max(0, Σ_k J_k − N_eff)  (energy beyond the noise)
//   closure        (G_model − G_fitted) / G_model
// The gap's sum runs over the channels the candidate moves (its held-out
// cost changes by ≥ 1 z² unit against the floor): a stiffness cannot close
// the IMU's gap, and that gap is no measure of how much of its own
// channels' gap it closes.
//   σ              jackknife of the K fold estimates.
// Rows: every candidate declares the channels its parameters act on
// (EffectCandidate::acts, from the effect's physics). Its replays are scored
// on their own rows in those channels and on the reference's rows in every
// other (ComposeRows); the reference is the model's replay, or in the
// forward selection the rows the selected effects were scored on.
// A candidate is significant when its penalised gain is > 0 and it closes at
// least min_closure of the held-out gap. The ranking
// orders the candidates by penalised gain. The log has a significant gap when
// a cell of the grid is significant or the best candidate is.
//
// Forward selection: the best significant candidate joins the model at its
// value; the candidates with a positive penalised gain alone are refitted on
// top of it (gain, gap and closure against the model so far), and the best
// joins while significant, up to max_selected effects. What the selected
// effects leave is the `after` grid, on the rows the selection scored (its
// significant cells: the unexplained gap, located). Confounding: a candidate whose
// held-out gain on top of a selected effect falls below a fifth of its gain alone
// explains the same residual (EffectFit::confounded_with).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/diagnosis/gap_grid.h"
#include "feeler/diagnosis/log_data.h"
#include "feeler/diagnosis/replay.h"
#include "feeler/diagnosis/spectra.h"

namespace feeler::diagnosis {

/// The sides of a channel's rows: the measured side (the log's readings as
/// the replay corrects, places or rotates them: θ decoded, Γ, the contact
/// points, the force's angle from the fused wall normal in A) and the
/// predicted side (the model's prediction of them).
enum RowSide : uint8_t {
  kMeasuredSide = 1,
  kPredictedSide = 2,
};

/// What the log's motion must show for a parameter component to enter a
/// channel beyond the attitude noise (bits; a component needs any one of
/// them): the body's tilt (roll or pitch varying, TiltObserved) or its
/// heading varying (HeadingObserved). A component without a need is always
/// fitted.
enum MotionNeed : uint8_t {
  kNeedsTilt = 1,
  kNeedsHeading = 2,
};

/// A channel a candidate's parameters act on, the side(s) they act on, and
/// the physical reason (docs/diagnosis.md, "What each candidate acts on").
struct ChannelAct {
  int channel = 0;
  uint8_t sides = 0;  ///< RowSide bits, at least one.
  std::string reason;
};

struct EffectCandidate {
  std::string effect;     ///< SYSTEM.md §10 id.
  std::string parameter;  ///< Its parameter's name.
  std::string unit;
  double half_range = 0.0;  ///< Coarse grid: model value ± half_range ...
  double min_value = -1e300, max_value = 1e300;  ///< ... clamped to these.
  /// A switch (0 or 1): scored at the model's setting and the other one.
  bool discrete = false;
  /// A vector (the lever arm's x, y, z): fitted component by component,
  /// each over the same grid, then scored held out at the folds' vectors.
  int components = 1;
  /// The channels the parameters act on (each once). The scoring takes these
  /// channels' rows from the candidate's replay and every other channel's
  /// from the reference (ComposeRows): a replay moves channels outside the
  /// effect's physics too (which contact frames are scored, the fused line
  /// the force is measured against), and such a move is no evidence for it.
  std::vector<ChannelAct> acts;
  /// Per component, the motion it needs (MotionNeed bits; empty or 0: none).
  /// A component whose need the log does not meet is reported not observed
  /// and not fitted, and counts no parameter.
  std::vector<uint8_t> needs;
  /// The channels the grid fit is made on when the log has rows in them
  /// (bit c; 0: every channel). The held-out scoring still takes every
  /// channel the candidate acts on.
  uint32_t fit_channels = 0;
};

/// The candidates: encoder_offset, time_offset, stiffness_scale,
/// ft_bias_drift, quadratic_drag (reported as the rod's C_D), added_mass (the
/// rod's C_A), motor_backlash, tip_sphere_radius, mocap_lever_arm (p_BM x, y, z),
/// tip_mass (the sphere's, kg), rod_length (L, m), large_deflection (a switch),
/// higher_modes (a switch: the free rod through the modal model; fitted only
/// where the stream's Nyquist frequency lies above the second mode's).
const std::vector<EffectCandidate>& Catalogue();

/// Whether every candidate declares what it acts on: at least one channel,
/// each a valid channel once, with a side and a reason; false names the
/// first candidate that does not (DiagnoseOptions::IsValid checks the
/// catalogue: an undeclared candidate is an error, not a silent pin).
bool CheckDeclarations(const std::vector<EffectCandidate>& candidates,
                       std::string* error);

/// The channels (bit c) whose rows a candidate is scored on from its own
/// replay: those it acts on, except the contact-force channel when it acts
/// on its predicted side alone. The replay keeps the two sides apart only
/// there (ReplayResult::force_rows): elsewhere a channel acted on from
/// either side takes the replay's rows.
uint32_t OwnRows(const EffectCandidate& candidate);
/// The channels whose predicted side alone the candidate acts on, of those
/// the replay keeps apart (the contact-force channel): the reference's
/// measured side (α, ŝ, σ per row) at the replay's friction μ.
uint32_t PredictedRows(const EffectCandidate& candidate);

/// The rows a candidate (or a set of selected effects) is scored on: per
/// channel, `own`'s (its replay) where `own_mask` has it and `ref`'s
/// elsewhere; a channel of `predicted_mask` outside `own_mask` takes `ref`'s
/// rows at friction `mu` (SetFriction). A channel goes with what belongs to
/// it: the moment's zero profile and predicted moments, the IMU channels'
/// biases and row autocorrelation, the contact force's ForceRows.
ReplayResult ComposeRows(ReplayResult own, const ReplayResult& ref, uint32_t own_mask,
                         uint32_t predicted_mask, double mu);

/// A candidate at a given value (the reported unit: the rod's C_D and C_A
/// for drag and added mass; a vector candidate takes all its components).
struct CandidateValue {
  std::string effect;
  std::vector<double> values;
};

struct DiagnoseOptions {
  int folds = 5;                     ///< K ≥ 2 blocks of equal duration.
  std::vector<std::string> effects;  ///< Candidate ids; empty: all.
  int coarse_points = 13;            ///< Odd, ≥ 5.
  int fine_points = 7;               ///< Odd, ≥ 3.
  /// A candidate must close at least this share of the held-out gap.
  double min_closure = 0.25;
  /// The gap a closure is taken of: the channels the candidate moves (its
  /// held-out cost at the fitted value differs from the reference's by at
  /// least moved_channel_z2, in units of z² against the noise floor), so that
  /// a channel's mismatch that the effect cannot touch does not dilute what
  /// it closes on its own channels; false: every channel (as before).
  bool closure_over_moved_channels = true;
  double moved_channel_z2 = 1.0;
  int max_selected = 3;  ///< Forward selection: at most this many effects.
  /// The moment channel's noise floor from the log itself (its finest
  /// octave), as a scale of the configured σ in [min_noise_scale, 1]: the gap
  /// (energy beyond the noise) and the closures are measured against it. The
  /// configured σ holds the model's allowance besides the sensor's noise, and
  /// an effect below it would close "0 % of a gap of 0".
  bool calibrate_noise = true;
  double min_noise_scale = 0.5;
  /// Candidates scored at given values, not fitted (DiagnosisResult::
  /// evaluated): the held-out gain, gap and closure the model would see
  /// with the effect at that value, against the same significance rule.
  /// A self-test gives the injected value here to tell a draw the log
  /// cannot show (gain at the truth below the rule's threshold) from a miss
  /// of the fit; the diagnosis itself never takes a value from outside.
  std::vector<CandidateValue> evaluate;
  bool evaluate_only = false;  ///< Only `evaluate`: no ranking, no selection.
  ReplayOptions replay;
  GapOptions gap;
  SpectrumOptions spectrum;              ///< The residual spectra (report.html).
  std::function<void(double)> progress;  ///< Fraction done.
  bool IsValid(std::string* error) const;
};

struct EffectFit {
  std::string effect, parameter, unit;
  double model_value = 0.0;  ///< The parameter in the model diagnosed.
  double value = 0.0;        ///< Fitted on the whole log.
  double sigma = 0.0;        ///< Jackknife over the folds.
  std::vector<double> fold_values;
  /// A vector candidate (EffectCandidate::components > 1): per component
  /// its name, model value, fitted value, σ and whether the log observes
  /// it (its cost over the coarse grid varies by more than the BIC
  /// penalty of one parameter; else it stays at the model's value and its
  /// σ is reported as not observed). value, sigma, model_value and
  /// fold_values above hold the first component.
  std::vector<std::string> component_names;
  std::vector<double> component_model_values, component_values, component_sigmas;
  std::vector<std::vector<double>> component_fold_values;
  std::vector<bool> component_observable;
  double heldout_gain = 0.0;
  double penalised_gain = 0.0;
  /// The BIC penalty taken off the gain (ln N_eff per fitted parameter; for
  /// an evaluated value, per parameter the candidate's fit would take).
  double penalty = 0.0;
  /// Held-out, in units of z², over the channels the closure counts
  /// (DiagnoseOptions::closure_over_moved_channels).
  double gap_before = 0.0, gap_after = 0.0;
  double closure = 0.0;  ///< Fraction of the gap closed.
  /// The same over every channel.
  double gap_before_all = 0.0, gap_after_all = 0.0, closure_all = 0.0;
  /// Held-out gap per channel before and after.
  std::vector<double> channel_gap_before, channel_gap_after;
  /// Per channel: whether the closure counts it (the candidate moves it).
  std::vector<bool> channel_counted;
  bool significant = false;
  /// Selected effects on top of which this one's held-out gain fell below a
  /// fifth of its gain alone (it explains the same residual).
  std::vector<std::string> confounded_with;
};

struct DiagnosisResult {
  ReplayResult baseline;  ///< The model's replay.
  GapGrid before;         ///< Its grid.
  /// The grid with the selected effects at their values (in sample), on the
  /// rows the selection scored them on: each selected effect's replay in the
  /// channels it acts on, the rows before it elsewhere (ComposeRows).
  GapGrid after;
  /// ReplayResult::moment_pred of the rows the selection scored: a selected
  /// effect's replay only if it declares the moment channel, otherwise the
  /// rows before it (the model's when none is selected).
  std::vector<double> moment_after;
  /// Per channel with enough rows: the Welch PSD of the model's residual and,
  /// when an effect is selected, of the residual with the selected effects
  /// (spectra.h; psd_after empty when none is).
  std::vector<ResidualSpectrum> spectra;
  std::vector<EffectFit> ranking;  ///< By penalised gain, best first.
  /// Forward selection: the effects added one at a time, each fitted and
  /// scored held out on top of those before it (gains and closures relative
  /// to the model with them). Empty: nothing significant.
  std::vector<EffectFit> selected;
  /// DiagnoseOptions::evaluate in its order: each candidate at its given
  /// value (value, component_values; no folds, σ 0), scored as the ranking's
  /// entries (heldout_gain: the model's cost less the cost at the value,
  /// each fold's channels floored at their noise; penalised_gain, closure,
  /// significant by the same rule).
  std::vector<EffectFit> evaluated;
  /// ln N_eff: the BIC penalty of one fitted parameter.
  double penalty_per_parameter = 0.0;
  bool significant_gap = false;
  int64_t rows = 0;
  /// Per channel: the residual's integrated autocorrelation time (rows).
  std::array<double, kNumChannels> correlation_time{};
  /// Per channel: the noise floor over the configured σ (DiagnoseOptions::
  /// calibrate_noise; 1: the configured σ).
  std::array<double, kNumChannels> noise_scale{1.0, 1.0, 1.0, 1.0, 1.0, 1.0};
  /// Candidates asked for but not fitted because the log cannot show them
  /// (the effect and why: "not observable: second mode at 48.3 Hz above the
  /// stream's Nyquist 38.5 Hz").
  struct NotObservable {
    std::string effect, reason;
  };
  std::vector<NotObservable> not_observable;
  /// The replays run, the baseline's included (a value scored on the
  /// reference's rows without a replay, the friction's, is not counted).
  int replays = 0;
  double seconds = 0.0;
};

/// Diagnoses `data` against `model`. False with *error for invalid options
/// or a log too short to cut into the folds (fewer than 20 rows a fold).
bool Diagnose(const LogData& data, const config::SystemConfig& model,
              const DiagnoseOptions& options, DiagnosisResult* result,
              std::string* error);

}  // namespace feeler::diagnosis
