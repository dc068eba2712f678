// The wall-following loop of SYSTEM.md §9, fed by the contact estimates a
// real controller gets (contact::ContactEstimator, once per haptic frame):
//  - the ROV moves at speed V along the wall; its yaw follows the wall's
//    direction ξ estimated from the recent contacts, φ̇ = k3 (ξ − φ);
//  - an outer loop keeps the distance d to the wall near d* (a velocity
//    along the wall normal, k_d (d − d*));
//  - the motor keeps the deflection ψ near ψ* (the contact force F* = c ψ*/L)
//    while in contact, and turns towards the wall to find it when not.
// Before the first contact the ROV holds its heading at speed V and the
// motor sweeps towards the wall's side. No allocation, no exception.
#pragma once

#include <Eigen/Core>
#include <string>

#include "feeler/config/wall_following_config.h"
#include "feeler/contact/contact_estimator.h"

namespace feeler::control {

/// The loop's gains and limits (config/wall_following_config.h).
using WallFollowerOptions = config::WallFollowingConfig;

struct WallFollowerCommand {
  Eigen::Vector3d nu_ref_B = Eigen::Vector3d::Zero();  ///< (u, v, r) reference in B.
  double theta_ref = 0.0;                              ///< Motor reference θ* (rad).
};

class WallFollower {
 public:
  WallFollower(const WallFollowerOptions& options, double initial_theta_ref);

  /// One control step after a haptic frame: `state` from the estimator,
  /// `yaw` the ROV's yaw (rad, from the pose used), dt since the last call.
  const WallFollowerCommand& Update(const contact::ContactState& state, double yaw,
                                    double dt);

  const WallFollowerCommand& command() const { return command_; }
  bool wall_found() const { return found_; }

 private:
  WallFollowerOptions options_;
  WallFollowerCommand command_;
  bool found_ = false;
};

}  // namespace feeler::control
