#include "feeler/control/wall_follower.h"

#include <gtest/gtest.h>

#include <cmath>

namespace feeler::control {
namespace {

// A wall along +y (x = 1 m), its normal out of the wall towards −x.
contact::ContactState WallState(double distance_m, bool in_contact, double psi) {
  contact::ContactState s;
  s.wall.valid = true;
  s.wall.distance_m = distance_m;
  s.wall.normal_W = Eigen::Vector3d(-1, 0, 0);
  s.wall.heading_rad = M_PI / 2;
  s.in_contact = in_contact;
  s.psi = psi;
  return s;
}

TEST(WallFollower, BeforeTheWallItHoldsHeadingAndSearchesTowardsTheWallSide) {
  WallFollowerOptions o;  // wall on the right (wall_side −1)
  WallFollower f(o, 0.2);
  EXPECT_DOUBLE_EQ(f.command().nu_ref_B.x(), o.speed_m_s);
  const contact::ContactState none;
  const double dt = 0.013;
  f.Update(none, 0.0, dt);
  EXPECT_FALSE(f.wall_found());
  EXPECT_EQ(f.command().nu_ref_B, Eigen::Vector3d(o.speed_m_s, 0, 0));
  // θ* decreases (towards the right) at the search speed.
  EXPECT_NEAR(f.command().theta_ref, 0.2 - o.search_speed_rad_s * dt, 1e-12);
  // ... and stops at its limit.
  for (int k = 0; k < 1000; ++k) f.Update(none, 0.0, dt);
  EXPECT_DOUBLE_EQ(f.command().theta_ref, o.min_angle_rad);
}

TEST(WallFollower, MovesAlongTheWallAndCorrectsTheDistanceAlongItsNormal) {
  WallFollowerOptions o;
  WallFollower f(o, 0.0);
  // Heading along the wall (+y), 0.1 m too far: velocity V along the wall and
  // k_d · 0.1 towards it (+x in W), in B (yaw π/2: x_B = +y_W, y_B = −x_W).
  f.Update(WallState(o.distance_m + 0.1, false, 0.0), M_PI / 2, 0.013);
  EXPECT_TRUE(f.wall_found());
  const Eigen::Vector3d& nu = f.command().nu_ref_B;
  EXPECT_NEAR(nu.x(), o.speed_m_s, 1e-12);
  EXPECT_NEAR(nu.y(), -o.distance_gain_per_s * 0.1, 1e-12);
  EXPECT_NEAR(nu.z(), 0.0, 1e-12);
  // Too close: away from the wall.
  f.Update(WallState(o.distance_m - 0.05, false, 0.0), M_PI / 2, 0.013);
  EXPECT_NEAR(f.command().nu_ref_B.y(), o.distance_gain_per_s * 0.05, 1e-12);
}

TEST(WallFollower, FollowsTheWallTangentNearestToItsHeading) {
  WallFollowerOptions o;
  WallFollower f(o, 0.0);
  // Heading −y + 0.2 rad: the tangent −y (not +y) is followed, the yaw rate
  // k3 (ξ − φ) turns it back by −0.2 rad, and the speed along −y is V.
  const double yaw = -M_PI / 2 + 0.2;
  f.Update(WallState(o.distance_m, false, 0.0), yaw, 0.013);
  const Eigen::Vector3d& nu = f.command().nu_ref_B;
  EXPECT_NEAR(nu.z(), -o.yaw_gain_per_s * 0.2, 1e-12);
  const Eigen::Vector2d v_W(std::cos(yaw) * nu.x() - std::sin(yaw) * nu.y(),
                            std::sin(yaw) * nu.x() + std::cos(yaw) * nu.y());
  EXPECT_NEAR(v_W.x(), 0.0, 1e-12);
  EXPECT_NEAR(v_W.y(), -o.speed_m_s, 1e-12);
}

TEST(WallFollower, InContactTheMotorRegulatesTheDeflectionMagnitude) {
  for (int side : {-1, 1}) {
    WallFollowerOptions o;
    o.wall_side = side;
    const double dt = 0.013;
    WallFollower f(o, 0.0);
    // |ψ| below ψ*: turn into the wall, at psi_gain · error.
    const double psi = 0.5 * o.psi_target_rad * side;
    f.Update(WallState(o.distance_m, true, psi), 0.0, dt);
    EXPECT_NEAR(f.command().theta_ref,
                side * o.psi_gain_per_s * 0.5 * o.psi_target_rad * dt, 1e-15)
        << "side " << side;
    // |ψ| above ψ*: back off (the sign of ψ does not matter, its magnitude does).
    WallFollower g(o, 0.0);
    g.Update(WallState(o.distance_m, true, -2.0 * o.psi_target_rad * side), 0.0, dt);
    EXPECT_NEAR(g.command().theta_ref, -side * o.psi_gain_per_s * o.psi_target_rad * dt,
                1e-15)
        << "side " << side;
  }
}

}  // namespace
}  // namespace feeler::control
