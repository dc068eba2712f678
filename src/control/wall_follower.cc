#include "feeler/control/wall_follower.h"

#include <algorithm>
#include <cmath>

namespace feeler::control {

WallFollower::WallFollower(const WallFollowerOptions& options, double initial_theta_ref)
    : options_(options) {
  command_.theta_ref = initial_theta_ref;
  command_.nu_ref_B = Eigen::Vector3d(options.speed_m_s, 0.0, 0.0);
}

const WallFollowerCommand& WallFollower::Update(const contact::ContactState& state,
                                                double yaw, double dt) {
  const WallFollowerOptions& o = options_;
  WallFollowerCommand& c = command_;
  if (state.wall.valid) {
    found_ = true;
    // ξ: the wall tangent closest to the current heading.
    double xi = state.wall.heading_rad;
    if (std::cos(xi - yaw) < 0) xi += M_PI;
    const Eigen::Vector3d& n = state.wall.normal_W;
    const Eigen::Vector2d v_W =
        o.speed_m_s * Eigen::Vector2d(std::cos(xi), std::sin(xi)) -
        o.distance_gain_per_s * (state.wall.distance_m - o.distance_m) *
            Eigen::Vector2d(n.x(), n.y());
    const double cy = std::cos(yaw), sy = std::sin(yaw);
    c.nu_ref_B =
        Eigen::Vector3d(cy * v_W.x() + sy * v_W.y(), -sy * v_W.x() + cy * v_W.y(),
                        o.yaw_gain_per_s * std::remainder(xi - yaw, 2.0 * M_PI));
  } else {
    c.nu_ref_B = Eigen::Vector3d(o.speed_m_s, 0.0, 0.0);
  }
  // The motor: regulate |ψ| in contact, search towards the wall otherwise.
  const double into_wall = o.wall_side > 0 ? 1.0 : -1.0;
  if (state.in_contact)
    c.theta_ref +=
        into_wall * o.psi_gain_per_s * (o.psi_target_rad - std::abs(state.psi)) * dt;
  else
    c.theta_ref += into_wall * o.search_speed_rad_s * dt;
  c.theta_ref = std::clamp(c.theta_ref, o.min_angle_rad, o.max_angle_rad);
  return c;
}

}  // namespace feeler::control
