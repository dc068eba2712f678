// Simulation jobs that compose the simulator with the rest of the library.
//
// The closed wall-following loop of SYSTEM.md §9 runs here, outside sim: a
// WallFollowingLoop listens to the simulator's own haptic frames and motion
// capture, decodes the frames (sensors::HapticDecoder), estimates the
// contacts from them and the latest pose (contact::ContactEstimator with an
// online PoseBuffer, no smoothing window) and lets control::WallFollower
// command the ROV's velocity and the motor through Simulator::SetCommand.
// The controller sees what a real one would: the decoded frames and the
// newest motion-capture pose, never the truth.
#pragma once

#include <memory>

#include "feeler/config/system_config.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace feeler::pipeline {

/// The closed loop on a Simulator (not owned; it must outlive the loop).
/// Construct it before the first Step(): it registers itself as a listener
/// and sets the controller's first command.
class WallFollowingLoop : public sim::SimulationListener {
 public:
  explicit WallFollowingLoop(sim::Simulator* simulator);
  ~WallFollowingLoop() override;
  WallFollowingLoop(const WallFollowingLoop&) = delete;
  WallFollowingLoop& operator=(const WallFollowingLoop&) = delete;

  void OnHaptic(int64_t stamp_ns, const char* frame,
                const sim::AntennaTruth& truth) override;
  void OnMocap(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
               const Eigen::Quaterniond& q_WM) override;
  /// The gyro: the body rate the contact detector's free-rod model is driven
  /// by (the newest pose's rate is a difference of two mocap samples).
  void OnImu(int64_t stamp_ns, const Eigen::Vector3d& w_B,
             const Eigen::Vector3d& f_B) override;

  /// Whether the controller has found the wall.
  bool wall_found() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Runs `scenario` into a log directory (sim::RecordLog); a `wall_follow`
/// scenario with its WallFollowingLoop. False with summary->error on an
/// invalid scenario, an unwritable output or a failed step.
bool SimulateScenario(const sim::Scenario& scenario, const config::SystemConfig& system,
                      const sim::SimulationOptions& options,
                      sim::SimulationSummary* summary);

}  // namespace feeler::pipeline
