name: calib_yaw
description: planar pool wall at x = 1 m; as calib_wall, but the heading turns by ±0.17 rad at every 0.1 m along the wall (yaw gain 3 /s, rates up to 0.9 rad/s) while the ROV weaves 0.555–0.605 m from the wall and taps on its right, so that the tip moves along the wall normal fast at fixed motor angle (the time offset's information) and the body turns often (the lever arm's); one depth per ≈ 40 s, two depths in 80 s
setup: mission
medium: water
# 80 s: both depths. The calibration states are seen through the taps (time
# offset: the body-fixed tip point's wall-normal speed × τ) and the turns
# (lever arm: the body's angular acceleration against the IMU), so, at the
# same motion, their σ falls as 1/√T (batch smoother, seeds 1–6/8):
#   time offset σ 0.49 ms at 25 s, 0.33 ms at 40 s; the estimates scatter as
#     σ (0.48, 0.33 ms) about 8 ms (mean −0.31 ± 0.17, −0.12 ± 0.12 ms): noise,
#     not a bias, so 40 s is what the issue's 1 ms (3σ) needs;
#   lever arm x, y σ 0.79 mm at 25 s, 0.60 at 40 s, 0.46 at 80 s; its error δ
#     moves every pose by R δ, and contacts within 10 % of clean need
#     |δ| ≲ 0.4 mm.
# More excitation at the same length costs more than it gives: twice the
# heading changes per metre with yaw gain 6 (σ_τ 0.39–1.2 ms, estimates
# 2.2–6.8 ms; clean contacts 1.05–1.24 mm against 0.92–0.99), ±0.26 rad
# (clean contacts 9–11 mm, cause not looked at), the motor sweep at 1 rad/s
# (σ_τ 0.35–0.40 ms but estimates 7.2–7.6 ms and contacts 1.23–1.47 mm) or
# yaw swings of ±0.3–0.6 rad away from the wall before tapping (lever arm σ
# 0.34–0.44 mm at 45 s, but the rod's drag in the fast turns is detected as
# contacts: precision 0.18–0.35). The rod's own dynamics and drag grow
# with the body's rates (these trials predate the contact filter's gyro rate
# and yaw acceleration, which removed calib_yaw's own false taps). A faster
# velocity loop (velocity_gain_per_s 6 or 10 with the doubled heading
# changes) leaves the yaw acceleration at 3.7 rad/s² RMS and the lever arm's
# σ at 0.66 mm in 25 s: the turns are as sharp as the vehicle makes them.
duration_s: 80
seed: 21
wall:
  type: plane
  plane:
    point_m: [1.0, 0.0, 0.0]
    normal: [-1.0, 0.0, 0.0]
  extent:
    along_m: [-1.6, 1.6]
    z_m: [-1.4, 0.0]
start: {x_m: 0.58, y_m: -0.9, depth_m: 0.5, yaw_rad: 1.5707963}
motion:
  type: waypoints
  speed_m_s: 0.08
  yaw_gain_per_s: 3.0
  arrive_radius_m: 0.04
  waypoints:
    - [0.555, -0.80, 0.5, 1.4008]
    - [0.605, -0.70, 0.5, 1.7408]
    - [0.555, -0.60, 0.5, 1.4008]
    - [0.605, -0.50, 0.5, 1.7408]
    - [0.555, -0.40, 0.5, 1.4008]
    - [0.605, -0.30, 0.5, 1.7408]
    - [0.555, -0.20, 0.5, 1.4008]
    - [0.605, -0.10, 0.5, 1.7408]
    - [0.555,  0.00, 0.5, 1.4008]
    - [0.605,  0.10, 0.5, 1.7408]
    - [0.555,  0.20, 0.5, 1.4008]
    - [0.605,  0.30, 0.5, 1.7408]
    - [0.555,  0.40, 0.5, 1.4008]
    - [0.605,  0.50, 0.5, 1.7408]
    - [0.555,  0.60, 0.5, 1.4008]
    - [0.605,  0.60, 0.9, 1.7408]
    - [0.555,  0.50, 0.9, 1.4008]
    - [0.605,  0.40, 0.9, 1.7408]
    - [0.555,  0.30, 0.9, 1.4008]
    - [0.605,  0.20, 0.9, 1.7408]
    - [0.555,  0.10, 0.9, 1.4008]
    - [0.605,  0.00, 0.9, 1.7408]
    - [0.555, -0.10, 0.9, 1.4008]
    - [0.605, -0.20, 0.9, 1.7408]
    - [0.555, -0.30, 0.9, 1.4008]
    - [0.605, -0.40, 0.9, 1.7408]
    - [0.555, -0.50, 0.9, 1.4008]
    - [0.605, -0.60, 0.9, 1.7408]
    - [0.555, -0.70, 0.9, 1.4008]
    - [0.605, -0.80, 0.9, 1.7408]
motor:
  type: sweep
  min_angle_rad: -1.11
  max_angle_rad: -0.57
  speed_rad_s: 0.5
