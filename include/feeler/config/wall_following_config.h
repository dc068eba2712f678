// The gains and limits of the wall-following loop of SYSTEM.md §9
// (control::WallFollower), in the config module so that scenario files and
// the controller share one description.
#pragma once

#include "feeler/config/archive.h"

namespace feeler::config {

struct WallFollowingConfig {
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

}  // namespace feeler::config
