// The contact simulator: runs a Scenario with the model module's physics at a
// fixed step and produces the sensor samples of a recorded log (LOG_FORMAT.md)
// with their ground truth.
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
// truth holds the contact point (on the shaft for a shaft contact) and the
// contact's Γ.
//
// Sensors sample the state between steps by linear interpolation, at their
// own (jittered) instants; stamps add the sensor latencies. Deterministic for
// a given seed (std::mt19937_64, one stream per sensor).
//
// Two ways to use it:
//  - Simulator: Create(), AddListener() for the samples, then Step() until it
//    returns false. In-process, nothing written (tests, estimators, the
//    closed loop of pipeline/closed_loop.h, which commands the ROV and the
//    motor through SetCommand()).
//  - Simulate(): the whole scenario written as a log directory with truth/.
//
//   auto sim = sim::Simulator::Create(scenario, system, scenario_dir, &error);
//   MyListener listener;              // a SimulationListener
//   sim->AddListener(&listener);
//   while (sim->Step()) {}
//   if (!sim->error().empty()) ...
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "feeler/config/system_config.h"
#include "feeler/sim/scenario.h"

namespace feeler::geometry {
class Wall;
}

namespace feeler::sim {

/// Log stamps are the simulated time plus this epoch (1 s): a ROS bag cannot
/// hold a record time before 1 ns, and the first rows of a log are at t = 0.
inline constexpr int64_t kLogEpochNs = 1000000000;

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

/// The true antenna state at the instant a haptic frame was sampled (the row
/// of truth/antenna.csv).
struct AntennaTruth {
  double theta_rad = 0.0;  ///< Antenna base angle θ (after backlash).
  double psi_rad = 0.0;    ///< Chord deflection ψ.
  double gamma_N_m = 0.0;  ///< Bending moment Γ at the base.
  bool contact = false;
  /// The wall point touched (W, m); NaN when not in contact.
  Eigen::Vector3d p_WC = Eigen::Vector3d::Constant(NAN);
  Eigen::Vector3d p_WT = Eigen::Vector3d::Zero();  ///< Tip-sphere centre (W, m).
};

/// Receives the samples as the simulator produces them, in time order within
/// each stream. Stamps are log stamps (ns, with latencies and kLogEpochNs).
/// Called from Simulator::Step(); a listener must not call Step().
class SimulationListener {
 public:
  virtual ~SimulationListener() = default;
  /// One haptic frame (`frame`: the 45 characters, NUL-terminated) and the
  /// truth at its sampling instant.
  virtual void OnHaptic(int64_t /*stamp_ns*/, const char* /*frame*/,
                        const AntennaTruth& /*truth*/) {}
  /// The motor references sent (ticks).
  virtual void OnMotorCommand(int64_t /*stamp_ns*/, int /*ticks1*/, int /*ticks2*/) {}
  /// The motion capture: pose of the tracked body M in W.
  virtual void OnMocap(int64_t /*stamp_ns*/, const Eigen::Vector3d& /*p_WM*/,
                       const Eigen::Quaterniond& /*q_WM*/) {}
  /// The IMU: angular rate (rad/s) and specific force (m/s²) in B.
  virtual void OnImu(int64_t /*stamp_ns*/, const Eigen::Vector3d& /*w_B*/,
                     const Eigen::Vector3d& /*f_B*/) {}
  virtual void OnDepth(int64_t /*stamp_ns*/, double /*depth_m*/) {}
  /// The true body pose at the motion-capture instants (stamped with the
  /// true time, no latency), also on bench logs and during occlusions.
  virtual void OnTruePose(int64_t /*stamp_ns*/, const Eigen::Isometry3d& /*X_WB*/) {}
};

/// Commands from an external controller (scenario motion `wall_follow`).
struct ExternalCommand {
  Eigen::Vector3d nu_ref_B = Eigen::Vector3d::Zero();  ///< (u, v, r) reference in B.
  double theta_ref_rad = 0.0;                          ///< Motor reference θ*.
};

class Simulator {
 public:
  /// Null with *error on an invalid wall or motor pattern. `scenario_dir`
  /// resolves relative wall files. The system's medium is the scenario's.
  static std::unique_ptr<Simulator> Create(const Scenario& scenario,
                                           const config::SystemConfig& system,
                                           const std::string& scenario_dir,
                                           std::string* error);
  ~Simulator();
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;

  /// `listener` (not owned) gets every sample from the next step on.
  void AddListener(SimulationListener* listener);

  /// True if the scenario's motion is `wall_follow`: the ROV velocity and the
  /// motor reference then come from SetCommand() (zero until it is called).
  bool externally_commanded() const;
  /// Used from the next step on.
  void SetCommand(const ExternalCommand& command);
  /// The motor reference at t = 0 (rad), for a controller's start.
  double initial_theta_ref_rad() const;

  /// One physics step and the samples due in it. False when the scenario
  /// has ended (no step taken) or on a failure (error() set).
  bool Step();

  double time_s() const;
  int64_t steps_done() const;
  int64_t steps_total() const;
  const std::string& error() const;
  /// Counters so far; simulated_s and wall_clock_s are filled by Simulate().
  const SimulationSummary& summary() const;

  const Scenario& scenario() const;
  /// The system parameters used (the scenario's medium applied).
  const config::SystemConfig& system() const;
  /// The wall, null in a scenario without one.
  const geometry::Wall* wall() const;

 private:
  struct Impl;
  explicit Simulator(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

struct SimulationOptions {
  std::string output_dir;    ///< Created if missing; existing log files are replaced.
  std::string scenario_dir;  ///< For relative wall files.
  std::string config_name = "bluerov2_antenna.yaml";  ///< Written to log.yaml.
  bool write_truth = true;
  /// Called now and then with the fraction of simulated time done.
  std::function<void(double)> progress;
};

/// Steps `simulator` to the end, writing the log directory (and truth/ if
/// options.write_truth) as it goes. False with summary->error on an
/// unwritable output or a failed step.
bool RecordLog(Simulator* simulator, const SimulationOptions& options,
               SimulationSummary* summary);

/// Create() and RecordLog() for an open-loop scenario. A `wall_follow`
/// scenario needs its controller: pipeline::SimulateScenario().
bool Simulate(const Scenario& scenario, const config::SystemConfig& system,
              const SimulationOptions& options, SimulationSummary* summary);

}  // namespace feeler::sim
