// The online interface inside a control loop: the wall-following loop of
// SYSTEM.md §9 against a small planar plant (ROV with a first-order velocity
// response, the identified servo model, a quasi-static rod on a plane wall).
// The plant's motion capture and decoded haptic samples go into
// feeler::pipeline::Online as they arrive; every haptic frame, the controller
// reads the contact state, ψ and the wall estimate from it and commands the
// ROV's velocity and the motor: yaw follows the wall's direction ξ, the
// distance loop keeps the wall at d*, and the motor keeps ψ near ψ*. Once a
// second the deferred work (the map) runs on the loop's own thread.
//
//   ./build/examples/wall_following [seconds]
// Prints the tracking once a second; exits 1 if the loop does not track.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "feeler/config/system_config.h"
#include "feeler/control/wall_follower.h"
#include "feeler/model/motor.h"
#include "feeler/pipeline/online.h"

using namespace feeler;

int main(int argc, char** argv) {
  const double duration = argc > 1 ? std::atof(argv[1]) : 40.0;
  config::SystemConfig cfg;  // the defaults of SYSTEM.md §3
  const double L = cfg.rod.length_m, h = cfg.joint.offset_m, r_tip = cfg.tip.radius_m;
  const double c = cfg.rod.stiffness();
  const double wall_x = 1.0;  // plane wall x = 1 m, normal −x (towards the ROV)

  // Controller set points and gains (§9): V = 0.08 m/s, d* = 0.45 m, ψ* = 0.05.
  control::WallFollowerOptions follow;
  follow.wall_side = -1;  // the wall is on the rod's right
  follow.max_angle_rad = 0.0;
  const double d_ref = follow.distance_m, psi_ref = follow.psi_target_rad;

  pipeline::Online::Options online_options = pipeline::Online::Options::FromConfig(cfg);
  online_options.use_window = false;  // the plant has no IMU
  pipeline::Online online(online_options);
  const double frame_dt = 1.0 / cfg.sensors.ft.rate_hz, step = 0.001;
  model::MotorModel motor(cfg.motor, cfg.model, step);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n01(0.0, 1.0);

  double x = 0.55, y = -1.0, yaw = M_PI / 2;  // ROV pose
  double u = 0, v = 0, r = 0;                 // body velocities
  motor.Reset(-0.6);
  control::WallFollower follower(follow, -0.6);
  double sum_d = 0, sum_psi = 0;
  int n_track = 0, contacts = 0;
  const double tick = 2 * M_PI / cfg.motor.ticks_per_rev;
  for (int k = 0; k * frame_dt < duration; ++k) {
    const double t = k * frame_dt;
    // --- plant: rod on the wall at the frame's instant.
    const double theta = motor.theta();
    const double x_A = x + h * std::cos(yaw), alpha = yaw + theta;
    const double reach = (wall_x - r_tip - x_A) / L;  // cos of the touching chord angle
    double psi = 0.0;
    if (L * std::cos(alpha) + x_A > wall_x - r_tip && std::abs(reach) < 1.0)
      psi = std::acos(reach) - alpha;  // the wall turns the chord back
    const double gamma = c * psi;
    // The wall pushes along its normal (−x); in A.
    const Eigen::Vector2d n_A(-std::cos(alpha), std::sin(alpha));
    const double arm = L * std::cos(psi) * n_A.y() - L * std::sin(psi) * n_A.x();
    const Eigen::Vector2d f_A =
        psi > 0 ? Eigen::Vector2d(gamma / arm * n_A) : Eigen::Vector2d(0, 0);

    // --- sensors: what a real controller gets.
    sensors::HapticSample s;
    s.stamp_ns = static_cast<int64_t>(std::llround(t * 1e9)) +
                 static_cast<int64_t>(std::llround(cfg.sensors.ft.latency_s * 1e9));
    s.wrench_A << f_A.x() + 0.005 * n01(rng), f_A.y() + 0.005 * n01(rng), 0, 0, 0,
        gamma + 0.001 * n01(rng);
    s.theta1 = std::round(theta / tick) * tick;
    // The motion capture of the body (M = B here), received after its latency.
    const Eigen::Vector3d p_WM(x + 0.001 * n01(rng), y + 0.001 * n01(rng), -0.5);
    const Eigen::Quaterniond q_WM(
        Eigen::AngleAxisd(yaw + 0.002 * n01(rng), Eigen::Vector3d::UnitZ()));
    online.PushMocap(
        static_cast<int64_t>(std::llround(t * 1e9)) +
            static_cast<int64_t>(std::llround(cfg.sensors.mocap.latency_s * 1e9)),
        p_WM, q_WM);
    online.PushHapticSample(s);
    const contact::ContactState& st = online.state();
    contacts += st.in_contact;
    if (k % static_cast<int>(1.0 / frame_dt) == 0)
      online.Solve();  // the map, off the frame

    // --- controller (SYSTEM.md §9), on the estimator's output.
    const control::WallFollowerCommand& cmd =
        follower.Update(st, online.yaw(yaw), frame_dt);
    const double u_cmd = cmd.nu_ref_B[0], v_cmd = cmd.nu_ref_B[1],
                 r_cmd = cmd.nu_ref_B[2];
    const double theta_ref = cmd.theta_ref;
    const bool found = follower.wall_found();
    if (found && t > 15.0) {
      sum_d += std::pow((wall_x - x) - d_ref, 2);
      sum_psi += std::pow(psi - psi_ref, 2);
      ++n_track;
    }
    if (k % static_cast<int>(1.0 / frame_dt) == 0)
      std::printf(
          "t %5.1f s  d %.3f m (est %.3f)  psi %.4f rad (est %.4f, target %.3f)  %s\n", t,
          wall_x - x, st.wall.valid ? st.wall.distance_m : NAN, psi, st.psi, psi_ref,
          st.in_contact ? "contact" : "free");

    // --- plant: ROV (first-order velocity response, 0.5 s) and servo over the frame.
    for (double tau = 0; tau < frame_dt; tau += step) {
      const double a = step / 0.5;
      u += a * (u_cmd - u);
      v += a * (v_cmd - v);
      r += a * (r_cmd - r);
      x += step * (u * std::cos(yaw) - v * std::sin(yaw));
      y += step * (u * std::sin(yaw) + v * std::cos(yaw));
      yaw += step * r;
      motor.Step(theta_ref);
    }
  }
  const double rms_d = n_track ? std::sqrt(sum_d / n_track) : INFINITY;
  const double rms_psi = n_track ? std::sqrt(sum_psi / n_track) : INFINITY;
  online.Solve();
  std::printf(
      "tracking after 15 s: distance RMS error %.4f m, deflection RMS error %.4f rad, "
      "%d contact frames, %lld map points\n",
      rms_d, rms_psi, contacts, static_cast<long long>(online.MapSummary().fused_points));
  // The loop tracks when the wall stays within 3 cm of d* and ψ within 0.015 rad of ψ*.
  return rms_d < 0.03 && rms_psi < 0.015 ? 0 : 1;
}
