// A simulation scenario (data/scenarios/*.yaml): the wall, the ROV's start and
// motion, the depth passes, the motor pattern, sensor settings, the injected
// effects of SYSTEM.md §10 and the seed. Loaded strictly (unknown keys, wrong
// types and out-of-range values are refused with file, line, key and reason).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "feeler/config/archive.h"
#include "feeler/config/system_config.h"
#include "feeler/config/wall_following_config.h"
#include "feeler/geometry/wall.h"

namespace feeler::sim {

// Where the ROV starts: B in W.
struct StartPose {
  double x_m = 0.0;
  double y_m = 0.0;
  double depth_m = 0.5;  ///< Positive down.
  double yaw_rad = 0.0;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("x_m", &x_m);
    a->Visit("y_m", &y_m);
    a->Visit("depth_m", &depth_m);
    a->Visit("yaw_rad", &yaw_rad);
  }
};

// How the ROV moves. A velocity loop (feed-forward of the damping plus a
// proportional term, thrust allocated and saturated) tracks the reference.
struct MotionConfig {
  /// hover | constant_velocity | waypoints | wall_follow (the closed loop of
  /// SYSTEM.md §9: the simulator decodes its own haptic frames, runs the
  /// contact estimator on them and the latest motion-capture pose, and the
  /// control::WallFollower, composed by pipeline::SimulateScenario, sets the ROV's
  /// velocity and the motor reference; the motor pattern is then unused).
  std::string type = "hover";
  /// constant_velocity: (u, v, r) in B (m/s, m/s, rad/s).
  Eigen::Vector3d velocity_B{0.0, 0.0, 0.0};
  /// waypoints: rows [x_m, y_m, depth_m, yaw_rad], visited in order, then held.
  config::Rows waypoints;
  double speed_m_s = 0.05;           ///< Cruise speed between waypoints.
  double arrive_radius_m = 0.02;     ///< A waypoint is reached within this distance.
  double velocity_gain_per_s = 3.0;  ///< Bandwidth of the velocity loop.
  double yaw_gain_per_s = 1.0;       ///< Yaw rate per rad of heading error.
  config::WallFollowingConfig wall_follow;  ///< For type wall_follow.

  template <typename A>
  void Serialize(A* a) {
    a->Visit("type", &type,
             config::OneOf({"hover", "constant_velocity", "waypoints", "wall_follow"}));
    a->Visit("velocity_B", &velocity_B);
    a->Visit("waypoints", &waypoints);
    a->Visit("speed_m_s", &speed_m_s, config::Positive());
    a->Visit("arrive_radius_m", &arrive_radius_m, config::Positive());
    a->Visit("velocity_gain_per_s", &velocity_gain_per_s, config::Positive());
    a->Visit("yaw_gain_per_s", &yaw_gain_per_s, config::Positive());
    a->Visit("wall_follow", &wall_follow);
    config::RequireIfValidating(a, type != "waypoints" || !waypoints.empty(), "waypoints",
                                "type waypoints needs at least one row");
    for (const auto& w : waypoints)
      config::RequireIfValidating(a, w.size() == 4, "waypoints",
                                  "each row is [x_m, y_m, depth_m, yaw_rad]");
  }
};

// Depth passes for motions that do not set depth themselves (hover,
// constant_velocity): rows [start_time_s, depth_m], piecewise constant; the
// depth loop moves between them. Empty: stay at the start depth.
struct DepthProfile {
  config::Rows passes;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("passes", &passes);
    for (const auto& p : passes)
      config::RequireIfValidating(a, p.size() == 2, "passes",
                                  "each row is [start_time_s, depth_m]");
  }
};

// What motor 1 is commanded to do.
struct MotorPattern {
  /// sweep: triangle between min/max at speed (tapping);
  /// hold: sweep towards the wall, then regulate ψ at psi_target_rad from the
  ///       measured Γ (as a real controller does);
  /// fixed: hold fixed_angle_rad; chirp / aprbs: bench excitations.
  std::string type = "sweep";
  double min_angle_rad = -0.6;
  double max_angle_rad = 0.6;
  double speed_rad_s = 0.5;
  double fixed_angle_rad = 0.0;
  double psi_target_rad = 0.05;   ///< hold: deflection to keep.
  double hold_gain_per_s = 2.0;   ///< hold: θ̇* per rad of ψ error.
  double command_rate_hz = 50.0;  ///< Rate of the references sent (motor_cmd.csv).
  // chirp
  std::string chirp_sweep = "logarithmic";  ///< linear | logarithmic
  double chirp_amplitude_rad = 0.1;
  double chirp_start_hz = 0.2;
  double chirp_end_hz = 15.0;
  double offset_rad = 0.0;  ///< chirp and aprbs: mean angle.
  // aprbs
  double aprbs_min_level_rad = -0.2;
  double aprbs_max_level_rad = 0.2;
  double aprbs_min_hold_s = 0.05;
  double aprbs_max_hold_s = 0.5;
  /// Bench: a release test after the excitation: hold the rod deflected by
  /// release_psi_rad with a finger for 1 s, then let go (ring-down). 0: none.
  double release_psi_rad = 0.0;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("type", &type, config::OneOf({"sweep", "hold", "fixed", "chirp", "aprbs"}));
    a->Visit("min_angle_rad", &min_angle_rad, config::InRange(-3.2, 3.2));
    a->Visit("max_angle_rad", &max_angle_rad, config::InRange(-3.2, 3.2));
    a->Visit("speed_rad_s", &speed_rad_s, config::Positive());
    a->Visit("fixed_angle_rad", &fixed_angle_rad, config::InRange(-3.2, 3.2));
    a->Visit("psi_target_rad", &psi_target_rad, config::InRange(-0.5, 0.5));
    a->Visit("hold_gain_per_s", &hold_gain_per_s, config::Positive());
    a->Visit("command_rate_hz", &command_rate_hz, config::InRange(1.0, 1000.0));
    a->Visit("chirp_sweep", &chirp_sweep, config::OneOf({"linear", "logarithmic"}));
    a->Visit("chirp_amplitude_rad", &chirp_amplitude_rad, config::Positive());
    a->Visit("chirp_start_hz", &chirp_start_hz, config::Positive());
    a->Visit("chirp_end_hz", &chirp_end_hz, config::Positive());
    a->Visit("offset_rad", &offset_rad, config::InRange(-3.2, 3.2));
    a->Visit("aprbs_min_level_rad", &aprbs_min_level_rad, config::InRange(-3.2, 3.2));
    a->Visit("aprbs_max_level_rad", &aprbs_max_level_rad, config::InRange(-3.2, 3.2));
    a->Visit("aprbs_min_hold_s", &aprbs_min_hold_s, config::Positive());
    a->Visit("aprbs_max_hold_s", &aprbs_max_hold_s, config::Positive());
    a->Visit("release_psi_rad", &release_psi_rad, config::InRange(-0.5, 0.5));
    config::RequireIfValidating(a, min_angle_rad < max_angle_rad, "max_angle_rad",
                                "must be > min_angle_rad");
  }
};

// Sensor timing and dropouts that the system config does not describe.
struct SensorSettings {
  double haptic_jitter_std_s = 0.0015;  ///< Std of the frame interval.
  /// Motion-capture occlusions: rows [start_s, end_s] without mocap samples.
  config::Rows mocap_dropouts;
  bool write_imu = true;
  bool write_depth = true;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("haptic_jitter_std_s", &haptic_jitter_std_s, config::InRange(0.0, 0.005));
    a->Visit("mocap_dropouts", &mocap_dropouts);
    a->Visit("write_imu", &write_imu);
    a->Visit("write_depth", &write_depth);
    for (const auto& d : mocap_dropouts)
      config::RequireIfValidating(a, d.size() == 2 && d[0] < d[1], "mocap_dropouts",
                                  "each row is [start_s, end_s] with start < end");
  }
};

// The effects of SYSTEM.md §10 as the simulator injects them. The model's
// switches (ModelEffects) say what physics the truth contains (by default
// what is physically there: the tip sphere, large deflection, drag, added
// mass); the others are sensor effects.
//   stiffness_scale.value    EI_true / EI_configured
//   tip_sphere_radius.value  the true radius (m) if > 0, else the configured one
//   encoder_offset.value     true zero − zero_ticks (ticks)
//   ft_bias_drift.value      drift rate of the Mz zero (N·m/s); forces drift
//                            by value / L (N/s)
//   time_offset.value        extra haptic latency (s, + late), unknown to the
//                            configured latency
//   mocap_lever_arm          p_BM = lever_arm_m when enabled
// Contact and rod physics (sim/rod_contact.h, sim/simulator.h):
//   shaft_contact            contact along the deflected rod (a < L)
//   contact_friction.value   Coulomb coefficient μ at the tip (stick–slip)
//   higher_modes.value       modes of the free rod's modal model (1–8)
struct SimEffects {
  config::ModelEffects model;
  config::EffectSwitch encoder_offset{false, 5.0};
  config::EffectSwitch ft_bias_drift{false, 1e-4};
  config::EffectSwitch time_offset{false, 0.02};
  config::EffectSwitch mocap_lever_arm{false, 0.0};
  Eigen::Vector3d lever_arm_m{0.05, 0.0, 0.15};

  template <typename A>
  void Serialize(A* a) {
    model.Serialize(a);
    a->Visit("encoder_offset", &encoder_offset);
    a->Visit("ft_bias_drift", &ft_bias_drift);
    a->Visit("time_offset", &time_offset);
    a->Visit("mocap_lever_arm", &mocap_lever_arm);
    a->Visit("lever_arm_m", &lever_arm_m);
  }
};

struct Scenario {
  std::string name;
  std::string description;
  std::string setup = "mission";  ///< mission | bench (fixed base, no ROV streams).
  /// System config: a file name (relative to the scenario or data/config/).
  std::string config = "bluerov2_antenna.yaml";
  std::string medium = "water";
  double duration_s = 60.0;
  int seed = 1;
  double physics_rate_hz = 1000.0;
  geometry::WallConfig wall;
  bool has_wall = true;  ///< false: free space (bench tests).
  StartPose start;
  MotionConfig motion;
  DepthProfile depth;
  MotorPattern motor;
  SensorSettings sensors;
  SimEffects effects;

  template <typename A>
  void Serialize(A* a) {
    a->Visit("name", &name);
    a->Visit("description", &description);
    a->Visit("setup", &setup, config::OneOf({"mission", "bench"}));
    a->Visit("config", &config);
    a->Visit("medium", &medium, config::OneOf({"water", "air"}));
    a->Visit("duration_s", &duration_s, config::InRange(0.01, 1e6));
    a->Visit("seed", &seed, config::InRange(0, 2147483647));
    a->Visit("physics_rate_hz", &physics_rate_hz, config::InRange(200.0, 20000.0));
    a->Visit("has_wall", &has_wall);
    a->Visit("wall", &wall);
    a->Visit("start", &start);
    a->Visit("motion", &motion);
    a->Visit("depth", &depth);
    a->Visit("motor", &motor);
    a->Visit("sensors", &sensors);
    a->Visit("effects", &effects);
  }
};

/// Loads a scenario file and its system config (`scenario.config`, resolved
/// next to the scenario, then in data/config/), then applies `overrides`
/// (`key=value`; keys starting with `config.` go to the system config, the
/// others to the scenario: `--set duration_s=10 --set effects.time_offset.enabled=true`).
/// False with a one-line error naming file, key and reason.
bool LoadScenario(const std::string& path, const std::vector<std::string>& overrides,
                  Scenario* scenario, config::SystemConfig* system, std::string* error);

/// The scenario's directory (for relative wall files); set by LoadScenario.
std::string ScenarioDirectory(const std::string& path);

/// The scenario as YAML (every key).
std::string ScenarioToYaml(const Scenario& scenario);

}  // namespace feeler::sim
