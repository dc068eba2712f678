// The system description (docs/SYSTEM.md §3): one struct per physical part, each
// with in-class defaults equal to the documented values and a Serialize() that
// lists its fields for the YAML loader, the writer and IsValid().
//
// Units are SI and carried in the key names (`length_m`, `cutoff_hz`). The YAML
// layout mirrors the struct nesting: `rod.length_m`, `sensors.ft.calibration`.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <string>

#include "feeler/config/archive.h"

namespace feeler::config {

// The carbon-fibre rod (SYSTEM.md §3, §6).
struct RodConfig {
  double length_m = 0.491;              ///< L, base clamp to tip-sphere centre.
  double diameter_m = 0.00197;          ///< d, for drag and added mass.
  double mass_kg = 0.0024;              ///< Rod mass (without the sphere).
  double youngs_modulus_pa = 1.15e11;   ///< E.
  double second_moment_m4 = 7.85e-13;   ///< I (the documented value).
  double drag_coefficient = 1.2;        ///< C_D of a cylinder in cross-flow.
  double added_mass_coefficient = 1.0;  ///< C_A of a cylinder (ρ π d²/4 per m).
  /// Structural (material) damping ratio ζ of every bending mode; a small
  /// linear term present in air and water, independent of the effect switches.
  double damping_ratio = 0.01;

  double EI() const { return youngs_modulus_pa * second_moment_m4; }
  /// Rotational stiffness at the base for a tip load, c = 3EI/L (N·m/rad).
  double stiffness() const { return 3.0 * EI() / length_m; }

  template <typename A>
  void Serialize(A* a) {
    a->Visit("length_m", &length_m, Positive());
    a->Visit("diameter_m", &diameter_m, Positive());
    a->Visit("mass_kg", &mass_kg, Positive());
    a->Visit("youngs_modulus_pa", &youngs_modulus_pa, Positive());
    a->Visit("second_moment_m4", &second_moment_m4, Positive());
    a->Visit("drag_coefficient", &drag_coefficient, NonNegative());
    a->Visit("added_mass_coefficient", &added_mass_coefficient, NonNegative());
    a->Visit("damping_ratio", &damping_ratio, InRange(0.0, 0.9));
  }
  bool IsValid(std::string* error) const { return ValidateStruct(*this, error, "rod"); }
};

// The tip sphere.
struct TipConfig {
  double radius_m = 0.004;              ///< r; not documented, configurable.
  double mass_kg = 0.00117;             ///< Sphere mass.
  double drag_coefficient = 0.47;       ///< C_D of a sphere.
  double added_mass_coefficient = 0.5;  ///< C_A of a sphere.

  template <typename A>
  void Serialize(A* a) {
    a->Visit("radius_m", &radius_m, NonNegative());
    a->Visit("mass_kg", &mass_kg, Positive());
    a->Visit("drag_coefficient", &drag_coefficient, NonNegative());
    a->Visit("added_mass_coefficient", &added_mass_coefficient, NonNegative());
  }
};

// Where motor 1's axis sits in B: p_BA = (offset_m, 0, height_m).
struct JointConfig {
  double offset_m = 0.3;  ///< h, forward of the centre of mass.
  double height_m = 0.0;  ///< z_a.

  template <typename A>
  void Serialize(A* a) {
    a->Visit("offset_m", &offset_m, Any());
    a->Visit("height_m", &height_m, Any());
  }
};

// Planar Fossen model of the BlueROV2 (SYSTEM.md §3, §8). Hydrodynamic
// derivatives keep Fossen's signs (added mass and damping are negative).
struct RovConfig {
  double mass_kg = 10.0;
  double inertia_zz_kg_m2 = 0.16;
  double added_mass_x_kg = -5.5;        ///< X_u̇.
  double added_mass_y_kg = -12.7;       ///< Y_v̇.
  double added_mass_yaw_kg_m2 = -0.12;  ///< N_ṙ.
  double linear_damping_x = -4.03;      ///< X_u (N·s/m).
  double linear_damping_y = -6.22;      ///< Y_v (N·s/m).
  double linear_damping_yaw = -0.07;    ///< N_r (N·m·s/rad).
  double drag_coefficient = 0.5;        ///< C_D of the quadratic drag.
  double area_x_m2 = 0.048;             ///< A_x.
  double area_y_m2 = 0.10;              ///< A_y.
  double area_yaw = 0.07;               ///< A_n (yaw "area", m⁵ as used).
  Eigen::Vector3d size_m{0.457, 0.338, 0.254};
  double water_density_kg_m3 = 1000.0;  ///< ρ.
  /// Thruster allocation, columns T1…T6, rows X Y Z K M N.
  Eigen::Matrix<double, 6, 6> thruster_allocation =
      (Eigen::Matrix<double, 6, 6>() << 0.7071, 0.7071, 0.7071, 0.7071, 0, 0,  //
       0.7071, -0.7071, -0.7071, 0.7071, 0, 0,                                 //
       0, 0, 0, 0, -1, -1,                                                     //
       0, 0, 0, 0, 0.115, -0.115,                                              //
       0, 0, 0, 0, 0, 0,                                                       //
       -0.1773, 0.1773, -0.1773, 0.1773, 0, 0)
          .finished();
  double max_thrust_n = 40.0;  ///< Per thruster (T200 at 16 V, forward).
  /// Regulated heave loop: critically damped, ω = 2/τ (a step 63 % done in
  /// ≈ 1.07 τ).
  double depth_time_constant_s = 1.0;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("mass_kg", &mass_kg, Positive());
    a->Visit("inertia_zz_kg_m2", &inertia_zz_kg_m2, Positive());
    a->Visit("added_mass_x_kg", &added_mass_x_kg, Any());
    a->Visit("added_mass_y_kg", &added_mass_y_kg, Any());
    a->Visit("added_mass_yaw_kg_m2", &added_mass_yaw_kg_m2, Any());
    a->Visit("linear_damping_x", &linear_damping_x, Any());
    a->Visit("linear_damping_y", &linear_damping_y, Any());
    a->Visit("linear_damping_yaw", &linear_damping_yaw, Any());
    a->Visit("drag_coefficient", &drag_coefficient, NonNegative());
    a->Visit("area_x_m2", &area_x_m2, NonNegative());
    a->Visit("area_y_m2", &area_y_m2, NonNegative());
    a->Visit("area_yaw", &area_yaw, NonNegative());
    a->Visit("size_m", &size_m, Positive());
    a->Visit("water_density_kg_m3", &water_density_kg_m3, Positive());
    a->Visit("thruster_allocation", &thruster_allocation, Any());
    a->Visit("max_thrust_n", &max_thrust_n, Positive());
    a->Visit("depth_time_constant_s", &depth_time_constant_s, Positive());
    RequireIfValidating(a, mass_kg - added_mass_x_kg > 0, "added_mass_x_kg",
                        "total surge mass m - X_udot must be > 0");
  }
};

// The position-controlled servo (SYSTEM.md §5): θ* → θ through
// G(s) = (b1 s + b0) / (s² + a1 s + a0).
struct MotorConfig {
  double b1 = -8.13;     ///< Numerator s coefficient (the non-minimum-phase zero).
  double b0 = 1597.0;    ///< Numerator constant.
  double a1 = 68.11;     ///< Denominator s coefficient.
  double a0 = 1597.0;    ///< Denominator constant.
  bool use_zero = true;  ///< false: the simplified Gp(s) = b0 / (s² + a1 s + a0).
  double velocity_limit_rad_s = 6.0;  ///< Saturation of θ̇ (XW430: ≈ 46 rpm).
  double steady_state_ratio = 0.985;  ///< Final θ / θ* (1–2 % short).
  int ticks_per_rev = 4096;
  int zero_ticks = 2048;  ///< Ticks at θ = 0.

  template <typename A>
  void Serialize(A* a) {
    a->Visit("b1", &b1, Any());
    a->Visit("b0", &b0, Positive());
    a->Visit("a1", &a1, Positive());
    a->Visit("a0", &a0, Positive());
    a->Visit("use_zero", &use_zero);
    a->Visit("velocity_limit_rad_s", &velocity_limit_rad_s, Positive());
    a->Visit("steady_state_ratio", &steady_state_ratio, InRange(0.5, 1.0));
    a->Visit("ticks_per_rev", &ticks_per_rev, InRange(2, 1 << 20));
    a->Visit("zero_ticks", &zero_ticks, InRange(-1000, 9999));
  }
};

// The Schunk Mini40 through the LTC1859 ADC and the 45-character frame.
struct FtSensorConfig {
  /// Volts → wrench [Fx Fy Fz Mx My Mz] (SYSTEM.md §4, measured).
  Eigen::Matrix<double, 6, 6> calibration =
      (Eigen::Matrix<double, 6, 6>() << -0.1, 0, 0, 3.1, 0.2, -3.4,  //
       0, -3.7, -0.2, 1.8, 0, 0,                                     //
       5.667, 0, 6, 0, 6, 0,                                         //
       0, 0, 0.073, 0, -0.0758, 0,                                   //
       -0.080, 0, 0.0436, 0, 0.0436, 0,                              //
       0, -0.04367, 0, -0.0436, 0.0022, -0.043)
          .finished();
  /// Mounting: R_AS, the sensor axes in A, a signed permutation applied to both
  /// force and moment. Identity: the sensor frame is aligned with A.
  Eigen::Matrix3d mounting = Eigen::Matrix3d::Identity();
  /// Noise standard deviation per wrench component (datasheet resolution).
  Eigen::Matrix<double, 6, 1> noise_std =
      (Eigen::Matrix<double, 6, 1>() << 0.005, 0.005, 0.01, 0.001, 0.001, 0.001)
          .finished();
  /// Measuring range per component; beyond it the channel saturates.
  Eigen::Matrix<double, 6, 1> range =
      (Eigen::Matrix<double, 6, 1>() << 20, 20, 60, 1, 1, 1).finished();
  double rate_hz = 77.0;  ///< Nominal frame rate; the real rate jitters.
  /// Stamp − sampling instant of a frame (transport through the boards); the
  /// alignment subtracts it.
  double latency_s = 0.010;
  /// The ADC's input range (LTC1859, ±10 V with margin): a channel field whose
  /// volts lie outside ±adc_range_v cannot come from the converter.
  double adc_range_v = 10.24;
  /// Valid motor position ticks in a frame (Dynamixel position mode: 0…4095).
  int ticks_min = 0;
  int ticks_max = 4095;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("calibration", &calibration, Any());
    a->Visit("adc_range_v", &adc_range_v, InRange(0.001, 25.0));
    a->Visit("ticks_min", &ticks_min, InRange(-1000, 8999));
    a->Visit("ticks_max", &ticks_max, InRange(-1000, 8999));
    RequireIfValidating(a, ticks_min <= ticks_max, "ticks_max", "must be >= ticks_min");
    a->Visit("mounting", &mounting, InRange(-1, 1));
    a->Visit("noise_std", &noise_std, NonNegative());
    a->Visit("range", &range, Positive());
    a->Visit("rate_hz", &rate_hz, InRange(1.0, 1e5));
    a->Visit("latency_s", &latency_s, InRange(0.0, 1.0));
  }
};

struct MocapConfig {
  double rate_hz = 100.0;
  double noise_std_m = 0.001;                        ///< Position noise per axis.
  double noise_std_rad = 0.002;                      ///< Attitude noise per axis.
  double latency_s = 0.0065;                         ///< Stamp = true time + latency.
  Eigen::Vector3d p_BM_m = Eigen::Vector3d::Zero();  ///< Lever arm X_BM (translation).
  double max_gap_s = 0.05;  ///< Longer gaps are not interpolated across.
  /// Outlier gate (contact/pose_buffer.h): a sample further from the
  /// constant-velocity extrapolation than outlier_sigmas of its noise plus what
  /// these accelerations allow is dropped (0 sigmas: gate off). Above the
  /// BlueROV2's reach (SYSTEM.md §3): 4 × 40 N × 0.707 / (10 + 5.5) kg ≈
  /// 7.3 m/s² in surge; 4 × 40 N × 0.177 m / 0.28 kg·m² ≈ 100 rad/s² in yaw.
  double outlier_sigmas = 6.0;
  double max_accel_m_s2 = 10.0;
  double max_angular_accel_rad_s2 = 150.0;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("rate_hz", &rate_hz, InRange(1.0, 1e4));
    a->Visit("noise_std_m", &noise_std_m, InRange(0.0, 1.0));
    a->Visit("noise_std_rad", &noise_std_rad, NonNegative());
    a->Visit("latency_s", &latency_s, InRange(0.0, 1.0));
    a->Visit("p_BM_m", &p_BM_m, Any());
    // Sizes the pose buffer (1e6 s would take 12 GB; 1e10 overflows its ns).
    a->Visit("max_gap_s", &max_gap_s, InRange(1e-4, 10.0));
    a->Visit("outlier_sigmas", &outlier_sigmas, InRange(0.0, 1000.0));
    a->Visit("max_accel_m_s2", &max_accel_m_s2, InRange(0.1, 1000.0));
    a->Visit("max_angular_accel_rad_s2", &max_angular_accel_rad_s2, InRange(0.1, 1e4));
  }
};

struct ImuConfig {
  double rate_hz = 100.0;
  double attitude_variance_rad2 = 1.5e-5;  ///< Measured 1e-5–2.5e-5.
  double gyro_noise_std_rad_s = 0.002;
  double accel_noise_std_m_s2 = 0.02;
  double gyro_bias_walk_rad_s2 = 1e-5;  ///< Random-walk density (rad/s/√s).
  double accel_bias_walk_m_s3 = 1e-4;   ///< Random-walk density (m/s²/√s).

  template <typename A>
  void Serialize(A* a) {
    a->Visit("rate_hz", &rate_hz, InRange(1.0, 1e5));
    a->Visit("attitude_variance_rad2", &attitude_variance_rad2, NonNegative());
    a->Visit("gyro_noise_std_rad_s", &gyro_noise_std_rad_s, NonNegative());
    a->Visit("accel_noise_std_m_s2", &accel_noise_std_m_s2, NonNegative());
    a->Visit("gyro_bias_walk_rad_s2", &gyro_bias_walk_rad_s2, NonNegative());
    a->Visit("accel_bias_walk_m_s3", &accel_bias_walk_m_s3, NonNegative());
  }
};

struct DepthSensorConfig {
  double rate_hz = 20.0;
  double variance_m2 = 1.5e-5;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("rate_hz", &rate_hz, InRange(0.01, 1e4));
    a->Visit("variance_m2", &variance_m2, NonNegative());
  }
};

struct SensorsConfig {
  FtSensorConfig ft;
  MocapConfig mocap;
  ImuConfig imu;
  DepthSensorConfig depth;
  /// The streams of one log start and end together (one recorder, every
  /// stream at ≥ 20 Hz): a stream whose first and last stamps are both shifted
  /// by more than this (s) from the haptic stream's, the same way, is reported
  /// as offset; one whose end alone is shifted, as a clock jump or a stream cut
  /// short (pipeline::LocaliseLog, summary.json warnings).
  double max_stream_offset_s = 0.1;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("ft", &ft);
    a->Visit("mocap", &mocap);
    a->Visit("imu", &imu);
    a->Visit("depth", &depth);
    a->Visit("max_stream_offset_s", &max_stream_offset_s, InRange(0.001, 10.0));
  }
};

// How haptic frames become wrenches (SYSTEM.md §4).
struct DecoderConfig {
  int bias_samples = 50;  ///< Frames averaged for the zero (rod at rest).
  /// After a frame with the reset flag: `keep_bias` (the strain-gauge offset is
  /// the sensor's, not the board's) or `rezero` (average the next bias_samples).
  std::string on_reset = "keep_bias";
  /// Low-pass filter on the zeroed wrench: `none` or `first_order` (a
  /// stamp-aware exponential filter, exact for any frame interval).
  std::string filter = "none";
  double cutoff_hz = 10.0;  ///< -3 dB frequency of the filter.
  /// Offline FT spike gate (sensors/haptic_decoder.h): a frame whose wrench
  /// leaves both neighbours by more than this fraction of a component's
  /// measuring range (sensors.ft.range) is dropped; 0 switches it off. On
  /// pool_wall the largest one-frame excursion is 0.56 % of the range (Mz), so
  /// 5 % leaves a factor 9. The online path takes each frame at once (no gate).
  double spike_fraction = 0.05;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("bias_samples", &bias_samples, InRange(1, 100000));
    a->Visit("on_reset", &on_reset, OneOf({"keep_bias", "rezero"}));
    a->Visit("filter", &filter, OneOf({"none", "first_order"}));
    a->Visit("cutoff_hz", &cutoff_hz, InRange(1e-3, 1e5));
    a->Visit("spike_fraction", &spike_fraction, InRange(0.0, 1.0));
  }
};

// One effect of SYSTEM.md §10 that the model can include. `enabled` switches
// the mechanism on; `value` is its parameter where it has one.
struct EffectSwitch {
  bool enabled = false;
  double value = 0.0;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("enabled", &enabled);
    a->Visit("value", &value, Any());
  }
};

// The model's effect switches (SYSTEM.md §10). The nominal model (thesis
// assumptions) has all of them off; the shipped default config turns on what is
// physically known to be there: the tip sphere, large deflection, water drag and
// added mass. The same ids name the effects in the simulator and the diagnosis.
struct ModelEffects {
  EffectSwitch stiffness_scale{false, 1.0};   ///< value: EI_true / EI_nominal.
  EffectSwitch tip_sphere_radius{true, 0.0};  ///< value unused: radius from tip.
  EffectSwitch large_deflection{true, 0.0};
  EffectSwitch quadratic_drag{true, 0.0};
  EffectSwitch added_mass{true, 0.0};
  EffectSwitch higher_modes{false, 3.0};  ///< value: number of modes.
  EffectSwitch shaft_contact{false, 0.0};
  EffectSwitch contact_friction{false, 0.3};    ///< value: friction coefficient.
  EffectSwitch motor_backlash{false, 0.00436};  ///< value: dead band (rad, 0.25°).

  template <typename A>
  void Serialize(A* a) {
    a->Visit("stiffness_scale", &stiffness_scale);
    a->Visit("tip_sphere_radius", &tip_sphere_radius);
    a->Visit("large_deflection", &large_deflection);
    a->Visit("quadratic_drag", &quadratic_drag);
    a->Visit("added_mass", &added_mass);
    a->Visit("higher_modes", &higher_modes);
    a->Visit("shaft_contact", &shaft_contact);
    a->Visit("contact_friction", &contact_friction);
    a->Visit("motor_backlash", &motor_backlash);
    RequireIfValidating(a, stiffness_scale.value > 0, "stiffness_scale.value",
                        "must be > 0");
    RequireIfValidating(a, higher_modes.value >= 1 && higher_modes.value <= 8,
                        "higher_modes.value", "number of modes must be in [1, 8]");
    RequireIfValidating(a, contact_friction.value >= 0, "contact_friction.value",
                        "must be >= 0");
    RequireIfValidating(a, motor_backlash.value >= 0, "motor_backlash.value",
                        "must be >= 0");
  }

  /// Every switch off: the thesis's nominal model (SYSTEM.md §6).
  static ModelEffects Nominal() {
    ModelEffects e;
    e.tip_sphere_radius.enabled = false;
    e.large_deflection.enabled = false;
    e.quadratic_drag.enabled = false;
    e.added_mass.enabled = false;
    return e;
  }
};

// The whole system. Loaded from YAML by LoadSystemConfig (config/yaml_config.h).
/// Contact detection and localisation (contact module).
struct ContactConfig {
  /// Contact starts when |Γ − Γ_free| exceeds on_sigma residual standard
  /// deviations and ends when it falls below off_sigma (hysteresis).
  double on_sigma = 5.0;
  double off_sigma = 2.5;
  /// Relative uncertainty of the free-rod moment model (drag, inertia).
  double free_model_rel_std = 0.1;
  /// Absolute floor of the free-rod model's uncertainty (N·m).
  double free_model_abs_std_N_m = 0.0005;
  int min_tap_frames = 2;  ///< Shorter detections are dropped as noise.
  /// Extra offset of the haptic stream relative to the motion capture (s),
  /// added to the FT latency: t_sample = stamp − ft.latency − time_offset.
  double time_offset_s = 0.0;
  double time_offset_std_s = 0.001;  ///< Its uncertainty (s), for the covariance.
  /// Half-width of the motion-capture smoother (s); 0 interpolates.
  double pose_half_window_s = 0.15;
  /// Offline: classify the frames around each detected tap with its fitted
  /// moment-angle line (onset and release frames below the threshold).
  bool refine_taps = true;
  /// Relative uncertainty of the rod stiffness c, for the covariance.
  double stiffness_rel_std = 0.01;
  /// A tap whose contact distance a = 3EI/slope is below this share of L is
  /// flagged as a shaft contact (with shaft_contact modelled).
  double shaft_distance_ratio = 0.85;
  /// How long contacts count for the wall estimate of the online interface (s).
  double wall_memory_s = 5.0;
  /// Prior spread of the wall normal's tilt out of the sweep plane (rad). The
  /// planar contact model (SYSTEM.md §7) cannot observe it, yet the touched
  /// point p_WT − r·n lies r·sin(tilt) above or below the tip's plane: the
  /// covariance gets (r·σ)² along the plane's normal. 0 for vertical walls.
  double wall_tilt_std_rad = 0.0;
  /// Plausibility gates (contact/contact_estimator.h). An encoder angle whose
  /// innovation exceeds this many σ of the θ filter's prediction is a glitch.
  double theta_gate_sigma = 8.0;
  /// Largest deflection the rod can take (rad): bounds the moment step
  /// between frames, c (ω_n ψ_max + θ̇_max) Δt + 6 σ_Γ.
  double max_deflection_rad = 0.35;
  /// Refused samples in a row after which the filters restart at the
  /// measurement (a real step rather than a glitch).
  int reinit_after_rejections = 3;
  /// A frame interval ≤ 0 or above this (s) is a clock jump or a gap: the
  /// filters restart.
  double max_frame_gap_s = 0.5;
  /// Track the FT moment zero's drift as a state of the free-rod filter.
  bool track_ft_bias = true;
  /// Prior standard deviation of the zero's drift rate (N·m/s).
  double ft_bias_rate_prior_N_m_s = 2.0e-3;
  /// Random walk of the drift rate (N·m/s per √s).
  double ft_bias_rate_walk = 1.0e-5;
  /// Start the zero's error b from the free rod's share of the decoder's zero:
  /// minus the free-rod model's mean moment over the decoder's zero frames
  /// (HapticSample::zero_window; model::FreeRodZero), and add its mean base
  /// force back to the measured force (docs/detection.md, "The decoder's
  /// zero"). Off (the default): b starts at 0, as the zero assumes the rod
  /// at rest. Off by default for two losses, traced and not the start's: the
  /// calib_yaw contacts with --calibrate all 2–13 % worse (the calibration's
  /// own bias), pool_wall at 1 rad/s two boundary frames more (coin flips).
  bool model_ft_zero = false;
  /// Drive the free rod over each frame by the servo's closed loop (SYSTEM.md
  /// §5) smoothed by the frame's own angle, instead of the θ filter's rate
  /// and acceleration held over the frame (ContactEstimator::set_servo_drive).
  /// Off by default: it brings the free rod's error at the sweep's
  /// turnarounds down to the moment noise, but the detector's allowance is
  /// not yet derived for it (docs/detection.md, "The free rod at the
  /// sweep's turnarounds").
  bool servo_drive = false;
  /// Offline (refine_taps): keep a tap only when its first frames from the
  /// touch on follow a held tip's moment–angle line, Γ = α + β (yaw + θ) with
  /// β ≤ 0 (SYSTEM.md §6), at the noise's 0.999 χ² quantile: a rod that the
  /// wall kicked between two frames and left rings freely, its moment rising
  /// and falling while the base turns one way (LogLocaliser;
  /// docs/detection.md, "mesh_wall and corrugated"). Off by default: on the
  /// ceiling table it drops only mesh_wall's kicked-rod taps, but a held tap
  /// of pool_wall at 0.5 rad/s, ζ 0.7, 0.4 mN·m (seed 2) too, recall 0.951.
  bool held_line_test = false;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("on_sigma", &on_sigma, Positive());
    a->Visit("off_sigma", &off_sigma, Positive());
    RequireIfValidating(a, off_sigma <= on_sigma, "off_sigma", "must be <= on_sigma");
    a->Visit("free_model_rel_std", &free_model_rel_std, NonNegative());
    a->Visit("free_model_abs_std_N_m", &free_model_abs_std_N_m, NonNegative());
    a->Visit("min_tap_frames", &min_tap_frames, InRange(1, 1000));
    a->Visit("time_offset_s", &time_offset_s, InRange(-1.0, 1.0));
    a->Visit("time_offset_std_s", &time_offset_std_s, InRange(0.0, 1.0));
    a->Visit("pose_half_window_s", &pose_half_window_s, InRange(0.0, 2.0));
    a->Visit("refine_taps", &refine_taps);
    a->Visit("stiffness_rel_std", &stiffness_rel_std, NonNegative());
    a->Visit("shaft_distance_ratio", &shaft_distance_ratio, InRange(0.0, 1.0));
    a->Visit("wall_memory_s", &wall_memory_s, InRange(1e-3, 86400.0));
    a->Visit("wall_tilt_std_rad", &wall_tilt_std_rad, InRange(0.0, 1.5));
    a->Visit("theta_gate_sigma", &theta_gate_sigma, InRange(3.0, 1000.0));
    a->Visit("max_deflection_rad", &max_deflection_rad, InRange(0.01, 1.5));
    a->Visit("reinit_after_rejections", &reinit_after_rejections, InRange(1, 1000));
    a->Visit("max_frame_gap_s", &max_frame_gap_s, InRange(0.01, 10.0));
    a->Visit("track_ft_bias", &track_ft_bias);
    a->Visit("ft_bias_rate_prior_N_m_s", &ft_bias_rate_prior_N_m_s, InRange(0.0, 0.1));
    a->Visit("ft_bias_rate_walk", &ft_bias_rate_walk, InRange(0.0, 0.01));
    a->Visit("model_ft_zero", &model_ft_zero);
    a->Visit("servo_drive", &servo_drive);
    a->Visit("held_line_test", &held_line_test);
  }
};

/// Self-calibration states of the batch smoother (estimation/calibration.h):
/// which are estimated, and each one's Gaussian prior. The contact states'
/// means are corrections to the values above (model.stiffness_scale,
/// motor.zero_ticks, contact.time_offset_s); the lever arm's prior mean is
/// sensors.mocap.p_BM_m.
struct CalibrationConfig {
  /// none, all, or a comma list of stiffness_scale, encoder_offset,
  /// ft_bias_drift, time_offset, mocap_lever_arm (`reconstruct --calibrate`
  /// overrides it).
  std::string states = "none";
  double stiffness_scale_prior = 1.0;  ///< c_true / c.
  double stiffness_scale_std = 0.1;
  double encoder_offset_prior_rad = 0.0;
  double encoder_offset_std_rad = 0.005;  ///< A zero set by hand: ~3 ticks.
  double time_offset_prior_s = 0.0;       ///< Extra haptic delay (+ late).
  double time_offset_std_s = 0.02;
  double lever_arm_std_m = 0.1;  ///< Per axis, about sensors.mocap.p_BM_m.
  /// The Mz zero left after the decoder's zeroing, at the log's start.
  double ft_bias_prior_N_m = 0.0;
  double ft_bias_std_N_m = 0.001;
  double ft_bias_walk_N_m_sqrt_s = 2e-4;  ///< Random walk between knots.
  double ft_bias_knot_interval_s = 2.0;
  /// A state counts as observed when its σ ≤ this share of its prior σ.
  double observable_std_ratio = 0.5;

  /// `states` is none, all or a comma list of the ids above.
  static bool StatesValid(const std::string& list) {
    if (list == "none" || list == "all") return true;
    static const char* const kIds[] = {"stiffness_scale", "encoder_offset",
                                       "ft_bias_drift", "time_offset", "mocap_lever_arm"};
    size_t begin = 0;
    while (true) {
      const size_t end = std::min(list.find(',', begin), list.size());
      const std::string id = list.substr(begin, end - begin);
      bool known = false;
      for (const char* k : kIds) known = known || id == k;
      if (!known) return false;
      if (end == list.size()) return true;
      begin = end + 1;
    }
  }

  template <typename A>
  void Serialize(A* a) {
    a->Visit("states", &states);
    RequireIfValidating(a, StatesValid(states), "states",
                        "must be none, all or a comma list of stiffness_scale, "
                        "encoder_offset, ft_bias_drift, time_offset, mocap_lever_arm");
    a->Visit("stiffness_scale_prior", &stiffness_scale_prior, InRange(0.5, 2.0));
    a->Visit("stiffness_scale_std", &stiffness_scale_std, InRange(1e-6, 1.0));
    a->Visit("encoder_offset_prior_rad", &encoder_offset_prior_rad, InRange(-0.5, 0.5));
    a->Visit("encoder_offset_std_rad", &encoder_offset_std_rad, InRange(1e-6, 0.5));
    a->Visit("time_offset_prior_s", &time_offset_prior_s, InRange(-1.0, 1.0));
    a->Visit("time_offset_std_s", &time_offset_std_s, InRange(1e-6, 1.0));
    a->Visit("lever_arm_std_m", &lever_arm_std_m, InRange(1e-6, 1.0));
    a->Visit("ft_bias_prior_N_m", &ft_bias_prior_N_m, InRange(-1.0, 1.0));
    a->Visit("ft_bias_std_N_m", &ft_bias_std_N_m, InRange(1e-9, 1.0));
    a->Visit("ft_bias_walk_N_m_sqrt_s", &ft_bias_walk_N_m_sqrt_s, InRange(1e-9, 0.1));
    a->Visit("ft_bias_knot_interval_s", &ft_bias_knot_interval_s, InRange(0.05, 3600.0));
    a->Visit("observable_std_ratio", &observable_std_ratio, InRange(0.01, 0.99));
  }
};

/// The estimators (estimation module).
struct EstimationConfig {
  CalibrationConfig calibration;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("calibration", &calibration);
  }
};

struct SystemConfig {
  std::string medium = "water";  ///< `water` or `air`.
  RodConfig rod;
  TipConfig tip;
  JointConfig joint;
  RovConfig rov;
  MotorConfig motor;
  SensorsConfig sensors;
  DecoderConfig decoder;
  ModelEffects model;
  ContactConfig contact;
  EstimationConfig estimation;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("medium", &medium, OneOf({"water", "air"}));
    a->Visit("rod", &rod);
    a->Visit("tip", &tip);
    a->Visit("joint", &joint);
    a->Visit("rov", &rov);
    a->Visit("motor", &motor);
    a->Visit("sensors", &sensors);
    a->Visit("decoder", &decoder);
    a->Visit("model", &model);
    a->Visit("contact", &contact);
    a->Visit("estimation", &estimation);
  }
  bool IsValid(std::string* error) const { return ValidateStruct(*this, error); }

  /// Fluid density for the medium (air 1.2 kg/m³).
  double fluid_density() const {
    return medium == "water" ? rov.water_density_kg_m3 : 1.2;
  }
};

}  // namespace feeler::config
