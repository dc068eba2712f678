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

#include "feeler/config/archive.h"
#include "feeler/contact/contact_estimator.h"

namespace feeler::control {

struct WallFollowerOptions {
  double speed_m_s = 0.08;           ///< V along the wall.
  double distance_m = 0.45;          ///< d*, body origin to wall.
  double distance_gain_per_s = 0.5;  ///< k_d.
  double yaw_gain_per_s = 1.0;       ///< k3.
  double psi_target_rad = 0.05;      ///< ψ* (magnitude).
  double psi_gain_per_s = 3.0;       ///< θ* rate per rad of ψ error.
  double search_speed_rad_s = 0.5;   ///< θ* rate while no contact.
  /// +1: the wall is on the rod's left (θ increasing pushes into it), −1 on
  /// its right.
  int wall_side = -1;
  double min_angle_rad = -1.5;  ///< Limits of θ*.
  double max_angle_rad = 1.5;

  template <typename A>
  void Serialize(A* a) {
    using namespace config;
    a->Visit("speed_m_s", &speed_m_s, NonNegative());
    a->Visit("distance_m", &distance_m, Positive());
    a->Visit("distance_gain_per_s", &distance_gain_per_s, NonNegative());
    a->Visit("yaw_gain_per_s", &yaw_gain_per_s, NonNegative());
    a->Visit("psi_target_rad", &psi_target_rad, InRange(0.0, 0.5));
    a->Visit("psi_gain_per_s", &psi_gain_per_s, NonNegative());
    a->Visit("search_speed_rad_s", &search_speed_rad_s, NonNegative());
    a->Visit("wall_side", &wall_side, InRange(-1, 1));
    RequireIfValidating(a, wall_side != 0, "wall_side",
                        "must be -1 (right) or +1 (left)");
    a->Visit("min_angle_rad", &min_angle_rad, InRange(-3.2, 3.2));
    a->Visit("max_angle_rad", &max_angle_rad, InRange(-3.2, 3.2));
    RequireIfValidating(a, min_angle_rad < max_angle_rad, "max_angle_rad",
                        "must be > min_angle_rad");
  }
};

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
