// Contact detection and localisation from the bending moment, the motor angle
// and the ROV pose (SYSTEM.md §6, §7).
//
// Detection. A Kalman filter runs the free rod of the model module
// (model::RodDynamics: drag from the sweep and from the ROV's motion, added
// mass, base inertia) driven by the measured motor angle (its rate and
// acceleration from a constant-acceleration filter on the encoder) and the
// pose's velocity and yaw rate (the yaw acceleration from the rate's change
// since the previous pose, bounded by the ROV's; the offline localiser and the
// online pipeline put the gyro's rate in the pose); it predicts the moment the
// free rod would feel. A wall
// tilted out of the vertical bends the rod out of the sweep plane too: the
// sensor reads Mz = Γ cos φ and My = −Γ sin φ (φ the bend plane's angle), and
// the free rod, bending in the sweep plane, predicts My = 0. A contact starts
// when the innovation (r, r_y) = (Mz − Γ_free, My), each with its zero's
// drift removed, has a chi-square (2 dof) against its covariance diag(σ²,
// σ_y²) beyond the quantile with the tail of |N(0,1)| > on_sigma (28.7 at
// 5σ), σ² = σ_Γ² + c² P_ψψ + model error², σ_y² = σ_My² + the zero's
// variance. The wall only pushes, along its normal: a contact ends when the
// push that holds the rod at the measured ψ with the tip still
// (model::RodDynamics::ContactForce with ψ̇ = −θ̇_abs: stiffness, drag,
// inertia, damping; quasi-statically Γ itself), taken with My along the
// tap's bend plane (My / Mz = −q, q from the tap's moments), falls below
// off_sigma of its noise. In contact the filter is held at the measured state (ψ = Γ/c,
// ψ̇ = −θ̇_abs), so that after a release it starts where the wall left the
// rod (at rest after a quasi-static release, ringing after a dynamic one).
//
// Plausibility (SYSTEM.md §5, §6). Each sample is tested before it enters
// the filters, and what is refused is counted (GateCounts):
//  - a non-finite wrench or angle refuses the frame;
//  - the encoder: an innovation of the constant-acceleration filter beyond
//    theta_gate_sigma of its prediction's σ, or a step since the last
//    accepted angle larger than the servo's velocity limit allows over the
//    interval, is a glitch: the frame is kept with the predicted angle;
//  - the moment: a step since the last accepted moment larger than the rod
//    can make in the interval (its free swing ω_n·ψ_max plus the base turning
//    at the velocity limit, times c, plus 6 σ of noise) refuses the frame;
//  - the clock: an interval ≤ 0 or beyond max_frame_gap_s.
// A clock jump, a run of reinit_after_rejections refused samples (a real
// step, not a glitch) or a non-finite filter state re-initialises the filters
// at the measurement; the rod model's base rate and acceleration are bounded
// by the servo's limits, so that no accepted input can make it diverge.
//
// FT zero. The moment's zero b drifts (SYSTEM.md §10, ft_bias_drift); it is
// a state of the free-rod filter with its rate, z = c ψ + b, the rate a
// random walk (ft_bias_rate_walk), updated only on free frames (a free rod's
// moment relaxes to its drag equilibrium at ω_n while the zero does not, so
// the two are separable). Γ below is the measured moment minus b. My's zero
// b_y is tracked the same way (z_y = b_y on free frames, the free rod giving
// no My). The decoder takes its zero on its first frames (and after a
// rezero) as if the rod were at rest; a rod bent then by its drag and
// inertia (the ROV turning from the start) leaves its mean moment Γ̄ in the
// zero. Over the decoder's zero frames (HapticSample::zero_window) a copy of
// the free rod runs open loop (from rest at the log's start), b is held at
// −Γ̄ of its moment so far (model::FreeRodZero) with the variance of that
// mean from the model's error, and the frames update the rod's state only
// (their sum is zero by construction); b starts from there. The lateral
// force's share, the model's mean base force, is added back to the tap's
// force (contact.model_ft_zero; docs/detection.md, "The decoder's zero").
//
// Localisation. ψ = Γ/c; the tip centre p_WT and the contact point
// p_WC = p_WX − ρ n_W from the measurement model (model/measurement_model.h:
// the configured large-deflection chord when enabled; X the tip or, for a
// shaft contact, the load point); the wall normal from the direction of the
// contact force measured in A (a frictionless contact pushes along the
// normal), summed over the tap so far. Its 3×3 covariance is propagated to
// first order, J Σ Jᵀ with J by automatic differentiation of the model, from
// the FT moment noise and the stiffness's relative error (through ψ), the
// encoder resolution (and backlash if modelled), the pose's position and
// attitude covariance, the time-offset uncertainty (through the contact
// point's velocity), the normal's direction error, the contact distance's
// (shaft contacts) and the wall's tilt out of the sweep plane.
//
// Online use (inside a controller, at the sensor rate): Update() takes each
// decoded sample and the pose at its instant; no allocation and no exception
// after construction. The wall estimate for the wall-following loop (§9)
// comes from the contacts of the last wall_memory_s of contact time, at any
// frame rate (forgotten by the actual interval between samples).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>

#include "feeler/config/system_config.h"
#include "feeler/contact/contact_types.h"
#include "feeler/contact/pose_buffer.h"
#include "feeler/sensors/haptic_decoder.h"

namespace feeler::model {
class MeasurementModel;
struct RodBaseMotion;
}  // namespace feeler::model

namespace feeler::contact {

/// The wall as the recent contacts see it, for the controller of §9.
struct WallEstimate {
  bool valid = false;
  /// Distance from the body origin to the wall plane through the recent
  /// contacts, along the wall normal (m).
  double distance_m = 0.0;
  Eigen::Vector3d normal_W = Eigen::Vector3d::Zero();  ///< Out of the wall, horizontal.
  double heading_rad = 0.0;  ///< Direction of the wall's horizontal tangent ξ.
  int contacts = 0;          ///< Contacts that made it.
};

/// What the plausibility gates refused since construction (or Reset()).
struct GateCounts {
  int64_t samples = 0;             ///< Samples seen.
  int64_t non_finite = 0;          ///< Frames refused: a non-finite wrench or angle.
  int64_t theta_rejected = 0;      ///< Encoder glitches: the predicted angle used.
  int64_t moment_rejected = 0;     ///< Frames refused: a moment step beyond the rod's.
  int64_t clock_jumps = 0;         ///< Intervals ≤ 0 or beyond max_frame_gap_s.
  int64_t reinitialisations = 0;   ///< Filters restarted at the measurement.
  int64_t filter_divergences = 0;  ///< ... of which the filter's state was non-finite.
};

/// The result of one Update().
struct ContactState {
  int64_t stamp_ns = 0;
  int64_t sample_time_ns = 0;  ///< The true sampling instant used for the pose.
  bool in_contact = false;
  bool onset = false;    ///< This sample started a tap.
  bool release = false;  ///< The previous sample was the tap's last.
  int tap = -1;          ///< Index of the current (or last) tap.
  double theta = 0.0;    ///< Motor angle used (rad): the prediction for a glitch.
  double theta_dot = 0.0;
  double gamma = 0.0;           ///< Measured Γ minus the FT zero's drift (N·m).
  double gamma_free = 0.0;      ///< Free-rod prediction (N·m).
  double residual_sigma = 0.0;  ///< σ of Γ − Γ_free (N·m).
  /// The out-of-plane moment My minus its zero's drift (N·m; the free rod
  /// bends in the sweep plane only, so its prediction is 0), and its σ.
  double moment_y = 0.0;
  double moment_y_sigma = 0.0;
  /// The onset statistic: the chi-square (2 dof) of (Γ − Γ_free, My) against
  /// their covariance.
  double onset_chi2 = 0.0;
  double psi = 0.0;        ///< Γ / c (rad).
  double ft_bias = 0.0;    ///< The FT moment zero's drift b (N·m).
  double ft_bias_y = 0.0;  ///< ... and My's zero's drift (N·m).
  /// b's rate ḃ (N·m/s) and the covariance of (b, ḃ) (N²·m², N²·m²/s,
  /// N²·m²/s²): with ft_bias, the filter's prediction at this frame.
  double ft_bias_rate = 0.0;
  Eigen::Matrix2d ft_bias_cov = Eigen::Matrix2d::Zero();
  /// The free rod's share of the decoder's zero (contact.model_ft_zero):
  /// the model's mean moment Γ̄ (N·m) and base force (Fx, Fy) in A (N) over
  /// the zero frames so far. b starts at −Γ̄; the true force is the measured
  /// one plus ft_zero_force (then −(b + Γ̄)/L in F_y for the drift since).
  double ft_zero_moment = 0.0;
  Eigen::Vector2d ft_zero_force = Eigen::Vector2d::Zero();
  /// The push a wall would give the rod to hold it at the measured ψ with
  /// the tip still (a moment about A, N·m, > 0 towards the tap's side; the
  /// last tap's side when free), from the rod's dynamics; and its σ.
  double wall_push = 0.0;
  double wall_push_std = 0.0;
  /// The push along the wall's normal: (wall_push, −My) taken along the
  /// tap's bend plane (1, q)/√(1 + q²), My / Mz = −q from the tap's moments
  /// (wall_push itself on a vertical wall); and its σ. The release test.
  double wall_push_normal = 0.0;
  double wall_push_normal_std = 0.0;
  /// ∂wall_push/∂θ̇ (N·m·s/rad): the rod's damping and the drag on the held
  /// rod; offline, a rate smoothed over the neighbouring frames replaces the
  /// causal filter's, which lags where the sweep turns.
  double wall_push_per_theta_dot = 0.0;
  /// The moment the free rod would settle to in this motion (its drag and
  /// inertia with the rod turning with the base, N·m): where a tap's
  /// moment–angle line meets it, the tip is at the wall with no force.
  double gamma_quasi_static = 0.0;
  /// The frame was refused (non-finite or implausible moment): the decision
  /// is the previous frame's, the filters did not see it.
  bool rejected = false;
  ContactPoint point;  ///< Valid when in_contact.
  RodSample rod;       ///< Always filled.
  WallEstimate wall;
};

/// The out-of-plane part of a tip contact (SYSTEM.md §6, a round rod on a
/// wall tilted out of the vertical): with the wall normal n in A, the tip
/// slides along the wall until tan χ = q tan ψ, q = n_z / n_y, and the sensor
/// reads My / Mz = −q. `q` is estimated from frames near the one localised
/// (ContactLocaliser::TiltFromMoments), with variance q_var; valid false: the
/// planar model (χ = 0, the normal in the plane of A).
struct OutOfPlane {
  bool valid = false;
  double q = 0.0;
  double q_var = 0.0;
};

/// Geometry and noise for localisation, from the system config.
class ContactLocaliser {
 public:
  explicit ContactLocaliser(const config::SystemConfig& config);

  /// q = n_z / n_y from the moments of n frames, s_gg = Σ Γ², s_gm = Σ Γ·(−My)
  /// (N²·m²): the least-squares slope of −My on Γ, with the prior q ~ N(0, 1)
  /// (a wall within ≈ 45° of the vertical) so that a few small moments give
  /// a small, uncertain tilt: q = s_gm / (s_gg + σ_M²), var σ_M² / (s_gg + σ_M²),
  /// σ_M the My noise.
  OutOfPlane TiltFromMoments(double s_gg, double s_gm, int n) const;
  /// Localise with the out-of-plane part of a tip contact: χ from ψ and q,
  /// the normal (n_A, n_y q) normalised; q's variance in the covariance.
  /// With tilt.valid false, or a shaft contact, the same as the planar
  /// Localise below.
  ContactPoint Localise(double theta, double psi, const Eigen::Vector2d& n_A,
                        double normal_var, const PoseEstimate& pose,
                        double contact_distance, double contact_distance_var,
                        const OutOfPlane& tilt) const;

  /// The contact point for deflection ψ at motor angle θ with the ROV at
  /// `pose`, wall normal n_A (unit, in the plane of A; zero: unknown, taken
  /// opposite to the deflection) of angular variance normal_var (rad²). a is
  /// the contact distance along the rod (L: at the tip), of variance
  /// contact_distance_var (m²).
  ContactPoint Localise(double theta, double psi, const Eigen::Vector2d& n_A,
                        double normal_var, const PoseEstimate& pose,
                        double contact_distance, double contact_distance_var = 0.0) const;
  /// The wall normal in the plane of A (unit) from the contact force summed
  /// over n samples in W (a frictionless contact pushes along the normal);
  /// returns its angular variance ≈ n σ_F² / |ΣF|². When the sum is within
  /// 3 σ_F √n of zero the normal is unknown: zero, variance (π/4)².
  double NormalFromForce(const Eigen::Vector3d& force_sum_W, int n,
                         const Eigen::Matrix3d& R_WA, Eigen::Vector2d* n_A) const;
  /// The rod's swept geometry at (θ, ψ, pose).
  RodSample Rod(double theta, double psi, const PoseEstimate& pose) const;
  /// The measurement model the localiser uses (the configured rod, its
  /// large-deflection chord and contact offsets).
  const model::MeasurementModel& model() const;

  double stiffness() const;
  /// The chord angle ψ (rad) of the base moment Γ (N·m) under the configured
  /// rod law (model::RodStatics::DeflectionFromMoment: the elastica's with
  /// large deflection, Γ / c otherwise).
  double DeflectionFromMoment(double gamma) const;
  double EI() const;
  double length() const;
  double tip_radius() const;
  double moment_std() const { return moment_std_; }
  double force_std() const { return force_std_; }  ///< Lateral FT force noise (N).
  double theta_var() const;                        ///< Encoder variance (rad²).
  const Eigen::Vector3d& p_BA() const { return p_BA_; }

  ~ContactLocaliser();
  ContactLocaliser(const ContactLocaliser&) = delete;
  ContactLocaliser& operator=(const ContactLocaliser&) = delete;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  Eigen::Vector3d p_BA_;
  double moment_std_;
  double force_std_;
};

class ContactEstimator {
 public:
  explicit ContactEstimator(const config::SystemConfig& config);
  ~ContactEstimator();
  ContactEstimator(const ContactEstimator&) = delete;
  ContactEstimator& operator=(const ContactEstimator&) = delete;

  /// The true sampling instant of a haptic frame stamped stamp_ns:
  /// stamp − ft.latency − contact.time_offset. The pose passed to Update()
  /// must be the pose at this instant.
  int64_t SampleTime(int64_t stamp_ns) const;

  /// One decoded haptic sample and the ROV pose at SampleTime(stamp).
  const ContactState& Update(const sensors::HapticSample& sample,
                             const PoseEstimate& pose);
  /// A sample without a usable pose (e.g. in a motion-capture gap): the
  /// detector still runs on Γ and θ; no point and no wall update.
  const ContactState& UpdateWithoutPose(const sensors::HapticSample& sample);

  const ContactState& state() const { return state_; }
  const ContactLocaliser& localiser() const { return localiser_; }
  int taps() const { return taps_; }
  const GateCounts& gates() const { return gates_; }
  void Reset();
  /// Drives the free rod over each frame interval by the servo's closed loop
  /// (SYSTEM.md §5: θ* a random walk in its rate, the loop's state smoothed
  /// by the frame's angle) instead of the constant-acceleration θ filter's
  /// rate and acceleration held from the interval's start; off by default
  /// (docs/detection.md: it brings the free rod's error at the sweep's
  /// turnarounds to the moment noise, and moves the onsets a frame earlier on
  /// some taps). Without the loop (motor.a0 or b0 zero) it stays off. Set it
  /// before the first sample (contact.servo_drive does, in the constructor):
  /// called later it restarts the filters at the next sample, ending a
  /// contact in progress, and counts no reinitialisation.
  void set_servo_drive(bool on);

 private:
  const ContactState& Step(const sensors::HapticSample& sample, const PoseEstimate* pose);
  void UpdateWall(const ContactPoint& p, const PoseEstimate& pose,
                  double sample_interval_s);
  // The antenna base's motion at the filtered θ with these rates, from the
  // last pose (none: the body at rest).
  model::RodBaseMotion BaseMotion(double theta_dot, double theta_ddot) const;
  // Restarts the θ and free-rod filters at the sample (the FT zero is kept).
  void Initialise(double theta, double gamma, int64_t t_ns);

  struct Filters;
  config::ContactConfig options_;
  int64_t offset_ns_;
  double nominal_interval_s_;  // 1 / the FT frame rate, for the first sample
  ContactLocaliser localiser_;
  std::unique_ptr<Filters> filters_;
  ContactState state_;
  int taps_ = 0;
  int suspect_run_ = 0;  // free samples in a row beyond off_sigma
  GateCounts gates_;
  int reject_run_ = 0;         // refused samples in a row
  double last_gamma_ = 0.0;    // last accepted Γ (zero not removed)
  int64_t last_gamma_ns_ = 0;  // ... and its instant
  double last_theta_ = 0.0;    // last accepted encoder angle
  int64_t last_theta_ns_ = 0;  // ... and its instant
  double tap_sign_ = 0.0;
  Eigen::Vector3d tap_force_W_ = Eigen::Vector3d::Zero();
  int tap_force_count_ = 0;
  // Σ Γ², Σ Γ·(−My) over the tap, forgotten (OutOfPlane).
  struct TiltSums {
    double gg = 0.0, gm = 0.0;
    int n = 0;
  } tap_tilt_;
  // Wall estimate: exponentially forgotten sums of contact normals and points.
  double wall_weight_ = 0.0;
  Eigen::Vector3d wall_normal_sum_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d wall_point_sum_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d wall_point_ = Eigen::Vector3d::Zero();
};

}  // namespace feeler::contact
