// Self-calibration states of the batch smoother (batch_smoother.h), each
// switchable, each with a Gaussian prior:
//   - stiffness scale s = c_true / c: the deflection is ψ = (Γ − b) / (s c);
//   - encoder zero offset δθ (rad): the motor angle is θ = θ̃ − δθ
//     (simulator: encoder_offset, true zero − zero_ticks);
//   - the Mz zero b(t) (N·m) as a random walk on knots, linear between them
//     (ft_bias_drift; residual to the contact filter's own zero tracking,
//     which owns the zero: TrackedFtBiasDrift);
//   - the haptic stream's extra delay τ (s, + late): the frame's true instant
//     is t − τ, the pose there p(t) − v(t) τ, R(t) Exp(−ω_B τ) (first order;
//     v through the IMU propagation, ω_B the bias-corrected gyro);
//   - the motion-capture lever arm p_BM (m, in B).
// The first four enter the contact factor (src/estimation/
// calibration_factors.h), the lever arm the mocap factor as a parameter block
// (MocapFactor::WithLeverArmBlock, src/estimation/factors.h). Each estimate is reported
// with its marginal σ (the information matrix of the whole problem, the other states
// marginalised out) and whether the log observed it: σ ≤ observable_std_ratio
// × prior σ. A state the log does not observe is reported as such, not as
// the prior's value.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"

namespace feeler::estimation {

/// The priors' means are what the config already holds: the contact states
/// are corrections to it (δθ 0, s 1, τ 0, b 0) on the contacts as localised
/// with it; the lever arm's is sensors.mocap.p_BM_m.
struct CalibrationOptions {
  bool stiffness_scale = false;
  bool encoder_offset = false;
  bool ft_bias = false;
  bool time_offset = false;
  bool lever_arm = false;

  /// Prior means (corrections to the config's values), σ, the Mz knots and
  /// the observability ratio: the config's estimation.calibration (its
  /// `states` is what SetStates last read).
  config::CalibrationConfig priors;
  /// Prior mean of p_BM (the configured lever arm).
  Eigen::Vector3d lever_arm_prior_m = Eigen::Vector3d::Zero();
  /// How the calibration's covariance is computed: kSchur eliminates the
  /// keyframes along their chain onto the patches and calibration states;
  /// kSparseLDLT factors the whole information matrix (the reference; the
  /// same σ to rounding).
  enum class CovarianceMethod { kSchur, kSparseLDLT };
  CovarianceMethod covariance_method = CovarianceMethod::kSchur;

  /// Any state in the contact factor (all but the lever arm).
  bool AnyContact() const {
    return stiffness_scale || encoder_offset || ft_bias || time_offset;
  }
  bool Any() const { return AnyContact() || lever_arm; }

  /// Sets the switches from `none`, `all` or a comma list of the ids
  /// stiffness_scale, encoder_offset, ft_bias_drift, time_offset,
  /// mocap_lever_arm. False with `*error` naming an unknown id.
  bool SetStates(const std::string& list, std::string* error);
  /// The switches as the comma list SetStates reads (`none` when all off).
  std::string StatesString() const;
  /// The switches and priors of the config's estimation.calibration, the
  /// lever arm's prior mean its sensors.mocap.p_BM_m.
  static CalibrationOptions FromConfig(const config::SystemConfig& system);
  bool IsValid(std::string* error) const;
};

/// One calibrated quantity.
struct CalibrationEstimate {
  std::string name;  ///< stiffness_scale, encoder_offset_rad, ...
  /// Who estimated it: "batch" (the smoother's calibration states) or
  /// "contact_filter" (the free-rod filter's FT zero, TrackedFtBias).
  std::string source = "batch";
  bool estimated = false;
  /// The log observed it (σ ≤ observable_std_ratio × prior σ). False: `value`
  /// stays the prior's and must not be read as an estimate.
  bool observable = false;
  double value = 0.0;
  /// Marginal σ (0 without a covariance): the larger of the model's (the
  /// information matrix) and the tap-clustered sandwich's (contact errors
  /// correlated within a tap, model errors).
  double std = 0.0;
  double model_std = 0.0;  ///< The information matrix's σ alone.
  double prior = 0.0;
  double prior_std = 0.0;
};

struct CalibrationResult {
  /// In this order, the estimated ones only: stiffness_scale,
  /// encoder_offset_rad, time_offset_s, lever_arm_x_m, _y_m, _z_m,
  /// ft_bias_residual_start_N_m, ft_bias_residual_end_N_m,
  /// ft_bias_residual_drift_N_m_s (the knots' mean rate over the log, from
  /// the first and last: what the contact filter's zero left); with
  /// AddTrackedFtBias, ft_bias_tracked_drift_N_m_s and ft_bias_drift_N_m_s.
  std::vector<CalibrationEstimate> estimates;
  bool covariance_ok = false;
  std::string covariance_message;
  /// How the covariance was computed: "schur" (the chain's Schur
  /// complement), "sparse_ldlt" (asked for, or the chain's blocks do not
  /// form a chain, its dense columns would exceed the memory budget, or its
  /// elimination failed) or empty when not computed.
  std::string covariance_method;
  /// Wall time of the covariance (s): the Jacobian, Σ_cc and the sandwich.
  double covariance_time_s = 0.0;
  /// Columns of H⁻¹ computed (n × this many): the estimated scalars and the
  /// first and last Mz knots, whatever the number of knots.
  int covariance_columns = 0;
  /// The Mz zero's knots (stamp, value N·m), with ft_bias.
  std::vector<int64_t> ft_bias_knot_stamps_ns;
  std::vector<double> ft_bias_knots_N_m;

  /// The estimate named `name`, or null.
  const CalibrationEstimate* Find(const std::string& name) const;
};

/// The contact filter's FT moment zero b at one free frame (contact.
/// track_ft_bias; ContactState::ft_bias, ft_bias_cov): the filter owns the
/// zero, the batch's knots estimate what it left (docs/calibration.md).
struct TrackedFtBiasSample {
  int64_t stamp_ns = 0;
  double b_N_m = 0.0;
  double b_var = 0.0;     ///< N²·m².
  double rate_var = 0.0;  ///< Of ḃ, N²·m²/s².
};

/// The drift rate of the zero the filter removed over the log
/// (`ft_bias_tracked_drift_N_m_s`, source "contact_filter"): the slope of
/// the tracked b over the free frames from the first one whose rate σ is
/// within twice the last one's (the filter has forgotten its start: the
/// decoder's zero, taken on a bent rod, is an offset, not a drift) to the
/// last. σ is the larger of the filter's (its zero's variance at both ends,
/// over the span) and the zero's own scatter about the line (√2 RMS over
/// the span; the free-rod model's errors are not white). Observed when the
/// filter's σ is ≤ observable_std_ratio × the rate's prior σ without a
/// free frame, √(rate_prior² + rate_walk² T); fewer than 2 s or 10 frames
/// after the settling: not observable, σ the prior's.
CalibrationEstimate TrackedFtBiasDrift(
    const std::vector<TrackedFtBiasSample>& free_frames, double rate_prior_std_N_m_s,
    double rate_walk_N_m_s_sqrt_s, double observable_std_ratio);

/// Appends the tracked drift and, as `ft_bias_drift_N_m_s`, the drift
/// removed from the contacts: the tracked one (the batch's residual knots,
/// `ft_bias_residual_*`, are reported beside it and not applied to the
/// contacts). No-op without the batch's residual estimate (ft_bias off).
void AddTrackedFtBias(const CalibrationEstimate& tracked, CalibrationResult* result);

}  // namespace feeler::estimation
