// The model replayed against a log (tracker issue 15, step 1): driven by the
// log's own measured inputs, it predicts the measured channels, and each
// prediction error is normalised by the configured sensor noise:
//  - kMotor: θ (encoder) against the servo model (model/motor.h) driven by
//    the commands θ* at their stamps; σ² = q²/12 + motor_model_std², q the
//    encoder tick;
//  - kMoment: Γ of the free rod against model/rod_dynamics driven by the
//    replayed θ, θ̇, θ̈ and, on mission logs, the smoothed motion capture's
//    base motion; in contact (and while a stationary base holds a deflection,
//    the bench's release test, or the rod leaves the free model by
//    hold_sigma towards the wall's side, a graze the localiser missed) the
//    rod is re-started from the measured deflection; the free frames just
//    before a contact whose residual already rises towards it belong to the
//    contact; the frames within settle_s after it are not scored but fix the
//    rod's state (deflection and rate) on leaving it by least squares;
//    σ² = σ_Mz² + moment_model_std²; the decoder's zero (the mean of its
//    first bias_samples frames) is off by its noise, a constant that is
//    profiled out of the rows (their weighted mean, shrunk by its prior σ_Mz²
//    / bias_samples);
//  - kContactNormal (mission logs): each contact point that contact::
//    LogLocaliser places, against the line through the mean contacts of the
//    other taps within surface_radius_m (the fused surface, locally), scored
//    only where those taps' own tangents show the wall straight between them
//    (a curved wall sampled once a tap is not resolved); σ from the
//    localiser's covariance along that normal and the line's own;
//  - kContactForce (mission logs): per tip contact frame of the contact
//    channel, the angle of the measured force (Fx, Fy in A) from the normal
//    of that same fused line (its direction from the other taps' points, not
//    from the force; oriented towards the rod's base, rotated into A with the
//    frame's pose and θ), against the friction model's lean: a tip slipping
//    along the wall at v_s (the slope of its own tap's tip points against
//    time within ±slip_window_s, along the line) carries a tangential force
//    μ F_n against the slip, α = −atan(μ v_s / √(v_s² + σ_v²)); a
//    frictionless tip (μ 0) pushes along the normal. The measured force
//    takes the decoder zero's share back: the model's free-rod base force
//    (model::FreeRodBaseForce) over the zero frames, as the moment's zero
//    takes the model's Γ over them. σ² = σ_F⊥² / |F|² (the
//    FT's Fx, Fy noise across the force) + the line's angle variance + the
//    mocap's yaw variance; frames with F_n below force_min_sigmas σ_F are
//    not scored;
//  - kImuGyro, kImuAccel (mission logs with imu.csv): the IMU against the
//    motion capture. The body's trajectory is the marker's moved through the
//    lever arm sample by sample (X_WB = X_WM X_BM⁻¹, so its second derivative
//    is a_WM − R_WB(ω̇×p_BM + ω×(ω×p_BM))) and smoothed by the localiser's own
//    contact::PoseBuffer: ω from its attitude fit, the acceleration from the
//    central difference of its velocities at t ± imu_diff_window_s. The IMU
//    goes through the same operator, so that the smoothing's lag and
//    attenuation cancel: its specific force is rotated into W with the
//    motion capture's smoothed attitude, gravity (9.81 m/s², the simulator's)
//    taken off, integrated twice (trapezoids) and the gyro integrated to an
//    attitude, and that pseudo-trajectory is pushed through a PoseBuffer
//    with the same window. The residual IMU − motion capture is rotated into
//    B (the IMU's frame: SYSTEM.md's IMU sits at the body's origin with its
//    axes) and a constant bias per axis is profiled out (its weighted mean).
//    σ² = σ_imu² Σ K_j² + σ_mocap² Σ c_i² (+ g² σ_att² on x, y for the
//    accelerometer): c_i and K_j are the weights with which the operator
//    takes a mocap sample and an IMU sample, found by pushing unit impulses
//    through the same PoseBuffer (ReplayResult::imu_noise_gain), σ_att² the
//    smoothed attitude's roll/pitch variance (PoseBuffer's covariance), the
//    gravity its error leaks. One row per axis every 1/imu_row_rate_hz s,
//    axis after axis (x, y, z), each in time order; a row takes the regimes
//    and regressors of the nearest haptic frame.
//
// The candidate effects (EffectValues) enter the replay as SYSTEM.md §10 and
// the simulator define them: the encoder offset moves the decoded θ, the time
// offset moves the haptic frames' sampling instants (and
// contact.time_offset_s), the FT drift is taken off Mz and Fy, the stiffness,
// drag and added-mass values go into the model's config, the backlash drives
// the rod through the gear's dead band (the encoder reads the servo before
// it), the tip radius enters the localiser's contact geometry, and the
// lever arm (all three components) is the localiser's and the IMU
// channels' p_BM;
// the tip mass and the rod length go into the model's rod (both move the
// resonance as the stiffness does, but also the moment's gain below it) and
// large_deflection switches the elastica's statics on or off; higher_modes
// replays the free rod through the modal model (model/modal.h), as the
// simulator's truth rod does: a contact or a hold restarts it from the
// static shape of the measured deflection, and the settle window's fit
// corrects its state along the probes' directions (the static shape and its
// rate), leaving the higher modes' ringing as the release started it. The base
// motion includes the ROV's acceleration (nu_dot, by central differences of
// the localiser's body velocities over ±nu_dot_window_s), as the simulator's
// rod sees it.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/diagnosis/log_data.h"

namespace feeler::diagnosis {

/// The candidate parameters of one replay, each in its effect's units.
struct EffectValues {
  double encoder_offset_ticks = 0.0;  ///< True zero − zero_ticks (ticks).
  double time_offset_s = 0.0;    ///< Haptic stream late by (s); contact.time_offset_s.
  double stiffness_scale = 1.0;  ///< EI / EI_configured.
  double ft_bias_drift_N_m_s = 0.0;  ///< Mz zero drift (N·m/s); Fy by value / L.
  double drag_scale = 1.0;           ///< × the configured drag coefficients (0: none).
  double added_mass_scale = 1.0;     ///< × the configured added-mass coefficients.
  double backlash_rad = 0.0;         ///< Gear dead band (rad); the rod follows it.
  double tip_radius_m = 0.0;         ///< Tip-sphere radius in the contact geometry (m).
  double lever_arm_x_m = 0.0;        ///< Motion-capture marker at p_BM (m) ...
  double lever_arm_y_m = 0.0;
  double lever_arm_z_m = 0.0;
  double tip_mass_kg = 0.0;       ///< The tip sphere's mass (m of the lumped rod).
  double rod_length_m = 0.0;      ///< L (c = 3EI/L, the lumped m L², the contact chord).
  double large_deflection = 0.0;  ///< 1: the elastica's statics; 0: the linear rod.
  /// 1: the free rod through model::ModalRodDynamics (effects.higher_modes,
  /// the model's number of modes); 0: the single-mode rod.
  double higher_modes = 0.0;
  /// Coulomb μ at the tip (effects.contact_friction): the contact-force
  /// channel's predicted lean of the force from the wall normal.
  double friction_mu = 0.0;
};
// Diagnose compares two EffectValues bytewise (a replay that differs in μ
// alone is not run again): doubles only, no padding.
static_assert(sizeof(EffectValues) == 16 * sizeof(double), "EffectValues: doubles only");

/// The values the model config itself holds (its switches: an effect that is
/// off is 0 for drag and added mass, 1 for the stiffness scale).
EffectValues ModelValues(const config::SystemConfig& model);
/// The model config with `values` in it.
config::SystemConfig ApplyEffects(const config::SystemConfig& model,
                                  const EffectValues& values);

enum Channel {
  kMotor = 0,
  kMoment = 1,
  kContactNormal = 2,
  kImuGyro = 3,
  kImuAccel = 4,
  kContactForce = 5,
};
inline constexpr int kNumChannels = 6;
/// The channels whose rows are a sequence of contact frames from many taps
/// (one band in the gap grid and the spectra: their order is their time).
inline bool IsContactChannel(int channel) {
  return channel == kContactNormal || channel == kContactForce;
}
const char* ChannelName(int channel);

/// Regime bits of a row (a row has one motion regime and one ROV regime).
enum Regime : uint8_t {
  kFreeSweep = 1,
  kLoading = 2,
  kUnloading = 4,
  kTurnaround = 8,
  kRovStill = 16,
  kRovMoving = 32,
  // Bins, independent of the regimes above: a row may be in either.
  kDeflected = 64,   ///< |ψ| (from Γ through the rod law) above deflected_rad.
  kFastSweep = 128,  ///< |θ̇| above half the log's p90 |θ̇|.
};
inline constexpr int kNumRegimes = 8;
inline constexpr int kNumExclusiveRegimes = 6;  ///< The first six: one motion, one ROV.
const char* RegimeName(int index);              ///< Of bit 1 << index.

/// Candidate regressors of the residual (issue 15, "Where").
enum Regressor {
  kThetaDot = 0,  ///< θ̇ (rad/s), replayed servo.
  kThetaDdot,     ///< θ̈ (rad/s²).
  kSweepDrag,     ///< θ̇ |θ̇| (rad²/s²).
  kRovDrag,       ///< |v| v of the base across the rod (m²/s²).
  kPsi,           ///< ψ = Γ / c (rad).
  kPsi2,          ///< ψ².
  kPsi3,          ///< ψ³.
  kSignThetaDot,  ///< sign θ̇.
  kTime,          ///< t (s) from the first frame.
  kTheta,         ///< θ (rad).
};
inline constexpr int kNumRegressors = 10;
const char* RegressorName(int regressor);

struct ResidualRow {
  double t_s = 0.0;  ///< Sampling instant from the first frame (s).
  double z = 0.0;    ///< Residual / σ.
  uint8_t regimes = 0;
  std::array<double, kNumRegressors> x{};
};

struct ReplayOptions {
  /// Servo model uncertainty added to the encoder's quantisation (rad); by
  /// default the commands' own tick (q/√12): θ* is known to a tick too.
  double motor_model_std_rad = 6.283185307179586 / 4096 / 3.4641016151377544;
  /// Free-rod model uncertainty added to the FT's Mz noise (N·m) and relative
  /// to the predicted moment; FromConfig takes contact.free_model_abs_std_N_m
  /// and contact.free_model_rel_std, the detector's own allowance.
  double moment_model_std_N_m = 0.0;
  double moment_model_rel_std = 0.0;
  double settle_s = 0.3;  ///< Free frames this soon after a contact are left out.
  double hold_sigma =
      10.0;  ///< Bench: |Γ − Γ_pred| beyond this σ with θ* still is a hold.
  double hold_still_s = 0.3;       ///< ... θ* unchanged this long.
  double turnaround_ratio = 0.25;  ///< Free frames with |θ̇| below this × p90 |θ̇|.
  double rov_still_m_s = 0.01;     ///< ROV speed below this: still.
  double deflected_rad = 0.02;     ///< Deflection bin: |ψ| above this.
  double surface_radius_m = 0.25;  ///< Neighbourhood of the local surface fit.
  int min_neighbours = 8;          ///< Fewer neighbours (other taps): no residual.
  /// Contact-force channel: frames whose force along the fused normal is
  /// below this many σ of the FT's Fx, Fy carry no angle (its error is not
  /// Gaussian there).
  double force_min_sigmas = 5.0;
  /// Contact-force channel: half-width of the local line fitted to a tap's
  /// tip points against time, whose slope is the tip's slip velocity along
  /// the wall (s).
  double slip_window_s = 0.1;
  /// How θ* is held between commands: `auto` holds it when most commands
  /// repeat the previous one (steps, APRBS) and interpolates it otherwise
  /// (Catmull–Rom: a sweep or a chirp sampled at the command rate);
  /// `linear` interpolates linearly. The motor residual's σ gets a quarter
  /// of the commands' local second difference (the interpolation's error at
  /// a corner).
  std::string command_hold = "auto";  ///< auto | hold | linear
  /// Held commands (steps, APRBS): fit the instant each level change reaches
  /// the servo, within the command period up to its stamp, to the encoder
  /// frames after it (replay.cc, ReplayMotor). The log stamps a change at the
  /// first command that carries it, up to a period after the servo took it;
  /// false applies each level from its stamp.
  bool fit_step_instants = true;
  /// Half-width of the central difference that gives the ROV's acceleration
  /// from the localiser's velocities (s); 0 leaves the acceleration out.
  double nu_dot_window_s = 0.1;
  /// IMU channels: half-width of the central difference of the smoothed
  /// velocities that gives the acceleration (s), and the rows' rate (Hz).
  /// The smoothing window (±0.25 s) makes faster rows redundant: at 10 Hz
  /// consecutive rows are nearly independent (lag-1 correlation ≈ 0.1), so
  /// the octave bands see white residuals; at 20 Hz it was 0.6 and the
  /// coloured residual's energy sat in the middle octaves.
  double imu_diff_window_s = 0.1;
  double imu_row_rate_hz = 10.0;
  /// Mission logs with a gyro: the localiser's poses from the motion capture
  /// with the gyro between its samples (replay.cc, GyroAidedPoses), which
  /// follows the ROV's yaw steps that the mocap's quadratic fit rounds off;
  /// false: the localiser's own PoseBuffer.
  bool gyro_aided_poses = true;

  bool IsValid(std::string* error) const;
  static ReplayOptions FromConfig(const config::SystemConfig& config);
};

struct ReplayResult {
  /// Per decoded frame: 1 when this replay took it as a contact (the
  /// localiser's decision, or a hold), 2 for a contact's first frame whose
  /// moment the free rod explains (not scored in the contact force); the
  /// mask for other replays.
  std::vector<uint8_t> contact;
  std::vector<size_t> contact_frame_index;
  std::array<std::vector<ResidualRow>, kNumChannels> channels;
  double frame_rate_hz = 0.0;  ///< Mean haptic rate.
  double duration_s = 0.0;
  int64_t contact_frames = 0;
  int64_t taps = 0;
  double stiffness_N_m_rad = 0.0;  ///< c of the replayed model.
  /// Held commands whose level change's instant was fitted to the encoder.
  int command_steps_fitted = 0;
  /// The FT zero's error profiled out of the moment rows (N·m).
  double zero_offset_N_m = 0.0;
  double zero_offset_cost = 0.0;  ///< Its prior's −2 log-likelihood.
  /// The zero's share of (Fx, Fy) in A that the contact-force channel adds
  /// back (N): the model's free-rod base force (model::FreeRodBaseForce)
  /// averaged over the decoder's zero frames.
  Eigen::Vector2d zero_force_N = Eigen::Vector2d::Zero();
  /// The IMU biases profiled out of the IMU rows (B; rad/s, m/s²).
  std::array<double, 3> imu_gyro_bias{}, imu_accel_bias{};
  /// Σ of the squared weights of the IMU channels' operator: gyro on a
  /// mocap attitude sample, on a gyro sample; acceleration on a mocap
  /// position sample, on an accelerometer sample (σ² = Σ gain · noise²).
  std::array<double, 4> imu_noise_gain{};
  double imu_row_rate_hz = 0.0;  ///< The IMU rows' rate (their bands' scale).
  /// The IMU rows' autocorrelation under the model (gyro, accel; lag 0 … L
  /// rows, 0 beyond): the smoothing operator colours their noise, and the
  /// gap grid gives each band the energy this implies (gap_grid.h).
  std::array<std::vector<double>, 2> imu_row_acf;
  /// Per decoded frame: the predicted Γ with the zero's share taken off
  /// (N·m; NaN where the replay predicts none), for the Bode overlay.
  std::vector<double> moment_pred;
  /// Frames whose pose came from a gyro-aided segment, and from the plain
  /// mocap smoother (an IMU gap; ReplayOptions::gyro_aided_poses; both 0
  /// when the localiser's own PoseBuffer gave the poses).
  int64_t aided_pose_frames = 0, plain_pose_frames = 0;
  /// A stretch of the frames' span without the gyro (an IMU step longer than
  /// 100 ms, or before its first or after its last sample): start (s, as
  /// ResidualRow::t_s, at the last sample before it), length (s) and the
  /// contact frames inside.
  struct ImuGap {
    double start_s = 0.0, length_s = 0.0;
    int64_t contact_frames = 0;
  };
  std::vector<ImuGap> imu_gaps;
  /// What the replay could not use as it is, one line each (an IMU gap, ...).
  std::vector<std::string> warnings;
  /// Per row of channels[kContactForce]: the measured angle α (rad), the
  /// slip direction ŝ in [−1, 1] and σ (rad); z = (α + atan(μ ŝ)) / σ.
  struct ForceRow {
    double alpha = 0.0, slip = 0.0, sigma = 1.0;
  };
  std::vector<ForceRow> force_rows;
};

/// The contact-force rows of `result` at friction `mu`: μ moves nothing else
/// a replay computes, so a replay at other values of μ and otherwise the
/// same values is `result` with these rows (Diagnose replays the friction
/// candidate's grid so).
void SetFriction(double mu, ReplayResult* result);

/// Replays `model` with `values` against `data`. Never fails: channels that
/// the log cannot feed (no motion capture: no contact channel) stay empty.
/// `contact_mask` (optional, one entry per decoded frame): the contact
/// decisions to use for the moment channel instead of this replay's own,
/// and its first frames left out of the contact force (`contact` above):
/// the model's own replay's `contact`, whose 2s a masked replay does not
/// write again (a masked replay's `contact` is no mask for another).
ReplayResult Replay(const LogData& data, const config::SystemConfig& model,
                    const EffectValues& values, const ReplayOptions& options,
                    const std::vector<uint8_t>* contact_mask = nullptr);

}  // namespace feeler::diagnosis
