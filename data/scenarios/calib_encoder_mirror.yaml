name: calib_encoder_mirror
description: planar pool wall at x = 1 m; the encoder-zero manoeuvre - the same 0.4 m of wall tapped on two legs whose chords are mirrored about the wall normal (levers +0.385 and -0.385 m), the first facing along the wall at x = 0.782 m, the second nearly facing it at x = 0.397 m, with a turn away from the wall between them; two rounds
setup: mission
# The encoder zero δθ turns the chord about the motor axis: a tip at lever l
# (the chord's reach along the wall, tip minus axis) moves along the wall
# normal by δθ·l. A wall patch takes an offset and a turn along its extent,
# so what it cannot absorb is the part of l that is not affine in the tap's
# place along the wall: δθ is seen where one place is touched with different
# levers (calib_encoder: 0.26 and 0.39 m, 0.02–0.03 m RMS left after the
# patches on seeds 1–2, σ 1.0–1.2 mrad in 80 s). Here every place is touched
# with l = +L sin α and −L sin α: 0.29–0.31 m RMS is left
# (scripts/encoder_zero_information.py).
# Geometry (L 0.491 m, h 0.3 m, tip radius r 0.004 m, sweep [θmin, θmax] =
# [−1.11, −0.57] rad, push p = 0.13 rad past first touch): chord angle from
# the wall normal α = 0.9 rad, l = ±0.385 m, the motor axis D = L cos α =
# 0.305 m from the touched point on both legs (x = 1 − r − D = 0.691 m).
# Leg A touches sweeping towards θmin: heading φA = α − (θmin + p) = 1.88;
# leg B is its mirror, touching sweeping towards θmax: φB = −α − (θmax − p)
# = −0.20. The ROV's centre for the spot s along the wall: x = 0.691 −
# h cos φ, y = s − h sin φ ∓ L sin α (A: 0.782, s − 0.671; B: 0.397, s +
# 0.445). Both legs cover s = −0.1 to 0.3 m with waypoints 0.031 m apart
# (≈ 0.015 m/s, a tap every ≈ 0.035 m); between them the ROV backs off to
# x = 0.15 m, where the rod cannot reach the wall at any heading, and turns.
# Two rounds (A, B, A, B) in 180 s, 49 taps.
# The rod bends the other way on leg B (ψ < 0), the mirror of leg A. The
# sweep reaches the wall from opposite directions on the two legs, so a gear
# play (±b/2 with the sweep's direction) moves both legs' tips the same way
# along the normal (an offset the patch takes), not as the zero does; with
# the play on (b = 4.36 mrad) seeds 1–3 give 4.33, 4.64, 4.91 ± 0.15–0.18
# mrad (docs/calibration.md; calib_encoder reads δθ − b/2). A constant Mz zero
# error β (δψ = β/c) moves the tip as δθ does on every manoeuvre: the
# contact filter's zero tracking between taps is what separates them.
# Figures (batch, --calibrate encoder_offset): without the effect
# (equivalently: the configured zero already right to the tick), seeds 1–12
# σ 0.13–0.23 mrad; 11 seeds within 1.2σ of zero (scatter 0.12 mrad), seed
# 8 +0.70 ± 0.19 mrad (3.7σ). 3 ticks (4.602 mrad), one pass: seeds 1–3
# 2.46, 2.74, 2.56 ± 0.34, 0.30, 0.42 mrad, short of the zero: the two legs'
# contacts, localised with the configured zero, lie 2 δθ l = 3.5 mm apart
# along the normal, beyond the wall patches' association gate (3σ ≈ 1.8
# mm), so the legs fall on different patches. Corrected in whole ticks and
# calibrated again until the correction is under a tick
# (docs/calibration.md): 4.55 ± 0.16, 4.61 ± 0.23, 4.63 ± 0.15 mrad in 3
# passes each. One round (the first 90 s, 31 taps): σ 0.20–0.40 mrad.
medium: water
duration_s: 180
seed: 21
wall:
  type: plane
  plane:
    point_m: [1.0, 0.0, 0.0]
    normal: [-1.0, 0.0, 0.0]
  extent:
    along_m: [-1.6, 1.6]
    z_m: [-1.4, 0.0]
start: {x_m: 0.782, y_m: -0.870, depth_m: 0.5, yaw_rad: 1.8800}
motion:
  type: waypoints
  speed_m_s: 0.15
  arrive_radius_m: 0.02
  yaw_gain_per_s: 1.0
  waypoints:
    - [0.782, -0.770, 0.5, 1.8800]
    - [0.782, -0.740, 0.5, 1.8800]
    - [0.782, -0.709, 0.5, 1.8800]
    - [0.782, -0.678, 0.5, 1.8800]
    - [0.782, -0.647, 0.5, 1.8800]
    - [0.782, -0.617, 0.5, 1.8800]
    - [0.782, -0.586, 0.5, 1.8800]
    - [0.782, -0.555, 0.5, 1.8800]
    - [0.782, -0.524, 0.5, 1.8800]
    - [0.782, -0.493, 0.5, 1.8800]
    - [0.782, -0.463, 0.5, 1.8800]
    - [0.782, -0.432, 0.5, 1.8800]
    - [0.782, -0.401, 0.5, 1.8800]
    - [0.782, -0.370, 0.5, 1.8800]
    - [0.150, -0.370, 0.5, 1.8800]
    - [0.150, 0.744, 0.5, -0.2000]
    - [0.297, 0.774, 0.5, -0.2000]
    - [0.397, 0.744, 0.5, -0.2000]
    - [0.397, 0.713, 0.5, -0.2000]
    - [0.397, 0.683, 0.5, -0.2000]
    - [0.397, 0.652, 0.5, -0.2000]
    - [0.397, 0.621, 0.5, -0.2000]
    - [0.397, 0.590, 0.5, -0.2000]
    - [0.397, 0.560, 0.5, -0.2000]
    - [0.397, 0.529, 0.5, -0.2000]
    - [0.397, 0.498, 0.5, -0.2000]
    - [0.397, 0.467, 0.5, -0.2000]
    - [0.397, 0.437, 0.5, -0.2000]
    - [0.397, 0.406, 0.5, -0.2000]
    - [0.397, 0.375, 0.5, -0.2000]
    - [0.397, 0.344, 0.5, -0.2000]
    - [0.150, 0.344, 0.5, -0.2000]
    - [0.150, -0.213, 0.5, 0.8400]
    - [0.150, -0.770, 0.5, 1.8800]
    - [0.682, -0.800, 0.5, 1.8800]
    - [0.782, -0.770, 0.5, 1.8800]
    - [0.782, -0.740, 0.5, 1.8800]
    - [0.782, -0.709, 0.5, 1.8800]
    - [0.782, -0.678, 0.5, 1.8800]
    - [0.782, -0.647, 0.5, 1.8800]
    - [0.782, -0.617, 0.5, 1.8800]
    - [0.782, -0.586, 0.5, 1.8800]
    - [0.782, -0.555, 0.5, 1.8800]
    - [0.782, -0.524, 0.5, 1.8800]
    - [0.782, -0.493, 0.5, 1.8800]
    - [0.782, -0.463, 0.5, 1.8800]
    - [0.782, -0.432, 0.5, 1.8800]
    - [0.782, -0.401, 0.5, 1.8800]
    - [0.782, -0.370, 0.5, 1.8800]
    - [0.150, -0.370, 0.5, 1.8800]
    - [0.150, 0.744, 0.5, -0.2000]
    - [0.297, 0.774, 0.5, -0.2000]
    - [0.397, 0.744, 0.5, -0.2000]
    - [0.397, 0.713, 0.5, -0.2000]
    - [0.397, 0.683, 0.5, -0.2000]
    - [0.397, 0.652, 0.5, -0.2000]
    - [0.397, 0.621, 0.5, -0.2000]
    - [0.397, 0.590, 0.5, -0.2000]
    - [0.397, 0.560, 0.5, -0.2000]
    - [0.397, 0.529, 0.5, -0.2000]
    - [0.397, 0.498, 0.5, -0.2000]
    - [0.397, 0.467, 0.5, -0.2000]
    - [0.397, 0.437, 0.5, -0.2000]
    - [0.397, 0.406, 0.5, -0.2000]
    - [0.397, 0.375, 0.5, -0.2000]
    - [0.397, 0.344, 0.5, -0.2000]
motor:
  type: sweep
  min_angle_rad: -1.11
  max_angle_rad: -0.57
  speed_rad_s: 0.5
