// The contact simulator: runs a Scenario with the model module's physics at a
// fixed step and writes a log directory in exactly the recorded format
// (LOG_FORMAT.md), plus truth/ (pose, antenna, wall.yaml, wall.ply, effects.yaml).
//
// Physics per step (1 kHz by default): the ROV (planar Fossen, RK4, depth
// loop) under a velocity loop with thrust allocation; the servo (exact ZOH of
// G(s), velocity limit, shortfall, backlash); the rod: single-mode lumped
// dynamics with drag and added mass (RK4), or with the higher_modes effect the
// modal model (ModalRodDynamics, effect value = number of modes) for the free
// rod. Contact (RodContactModel, sim/rod_contact.h) is a unilateral
// constraint: when the free step would bring the tip sphere within its radius
// of the wall, ψ is projected onto SignedDistance(p_WT(ψ)) = r (regula falsi,
// |residual| < 1e-10 m) and ψ̇ follows from the projection (an inelastic
// impact); the rod releases by itself when the free motion moves away from the
// wall, i.e. when the wall would have to pull. With shaft_contact the rod's
// deflected centreline is tested against the wall too and a contact at a < L is
// solved as an Euler–Bernoulli point load (Γ = 3EI y_a / a²); with
// contact_friction the tip sticks and slips (Coulomb, μ = effect value). The
// truth (truth/antenna.csv) holds the contact point (on the shaft for a shaft
// contact) and the contact's Γ.
//
// Sensors sample the state between steps by linear interpolation, at their
// own (jittered) instants; stamps add the sensor latencies. Deterministic for
// a given seed (std::mt19937_64, one stream per sensor).
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "feeler/config/system_config.h"
#include "feeler/sim/scenario.h"

namespace feeler::sim {

/// Log stamps are the simulated time plus this epoch (1 s): a ROS bag cannot
/// hold a record time before 1 ns, and the first rows of a log are at t = 0.
inline constexpr int64_t kLogEpochNs = 1000000000;

struct SimulationOptions {
  std::string output_dir;    ///< Created if missing; existing log files are replaced.
  std::string scenario_dir;  ///< For relative wall files.
  std::string config_name = "bluerov2_antenna.yaml";  ///< Written to log.yaml.
  bool write_truth = true;
  /// Called now and then with the fraction of simulated time done.
  std::function<void(double)> progress;
};

struct SimulationSummary {
  double simulated_s = 0.0;
  double wall_clock_s = 0.0;
  int64_t steps = 0;
  int64_t haptic_frames = 0;
  int64_t contact_frames = 0;  ///< Frames sampled in contact (tip or shaft).
  int64_t mocap_samples = 0;
  int64_t mocap_dropped = 0;  ///< Samples lost to occlusion intervals.
  int64_t imu_samples = 0;
  int64_t depth_samples = 0;
  int64_t saturated_frames = 0;  ///< Frames with a wrench component at its range.
  double max_abs_psi_rad = 0.0;
  /// Steps where the tip met the surface head-on and no deflection kept it
  /// out (the deflection was held); 0 in a well-posed scenario.
  int64_t unresolved_contacts = 0;
  std::string error;

  std::string BriefReport() const;
};

/// Runs `scenario` with the system parameters `system`. False with
/// summary->error on an invalid wall, an unwritable output or a failed
/// contact solve.
bool Simulate(const Scenario& scenario, const config::SystemConfig& system,
              const SimulationOptions& options, SimulationSummary* summary);

}  // namespace feeler::sim
