# feeler system configuration: the BlueROV2 with the active antenna.
# Every parameter of docs SYSTEM.md §3, SI units (the unit is in the key name).
# Keys left out keep their built-in defaults; unknown keys are an error.
medium: water            # water | air

rod:                     # carbon-fibre rod (measured)
  length_m: 0.491        # L, clamp to tip-sphere centre
  diameter_m: 0.00197
  mass_kg: 0.0024
  youngs_modulus_pa: 1.15e11
  second_moment_m4: 7.85e-13   # documented value (pi d^4/64 would give 7.39e-13)
  drag_coefficient: 1.2        # cylinder in cross-flow
  added_mass_coefficient: 1.0  # cylinder: rho pi d^2/4 per metre
  damping_ratio: 0.01          # structural damping of every bending mode

tip:                     # tip sphere
  radius_m: 0.004        # not documented; configurable
  mass_kg: 0.00117
  drag_coefficient: 0.47
  added_mass_coefficient: 0.5

joint:                   # motor-1 axis in B: p_BA = (offset_m, 0, height_m)
  offset_m: 0.3
  height_m: 0.0

rov:                     # planar Fossen model, Fossen's signs (SYSTEM.md §8)
  mass_kg: 10.0
  inertia_zz_kg_m2: 0.16
  added_mass_x_kg: -5.5
  added_mass_y_kg: -12.7
  added_mass_yaw_kg_m2: -0.12
  linear_damping_x: -4.03
  linear_damping_y: -6.22
  linear_damping_yaw: -0.07
  drag_coefficient: 0.5
  area_x_m2: 0.048
  area_y_m2: 0.10
  area_yaw: 0.07
  size_m: [0.457, 0.338, 0.254]
  water_density_kg_m3: 1000.0
  thruster_allocation:   # columns T1..T6, rows X Y Z K M N
    - [ 0.7071,  0.7071,  0.7071,  0.7071,  0.0,    0.0  ]
    - [ 0.7071, -0.7071, -0.7071,  0.7071,  0.0,    0.0  ]
    - [ 0.0,     0.0,     0.0,     0.0,    -1.0,   -1.0  ]
    - [ 0.0,     0.0,     0.0,     0.0,     0.115, -0.115]
    - [ 0.0,     0.0,     0.0,     0.0,     0.0,    0.0  ]
    - [-0.1773,  0.1773, -0.1773,  0.1773,  0.0,    0.0  ]   # yaw signs alternate (see README)
  max_thrust_n: 40.0
  depth_time_constant_s: 1.0

motor:                   # servo closed loop G(s) = (b1 s + b0)/(s^2 + a1 s + a0)
  b1: -8.13
  b0: 1597.0
  a1: 68.11
  a0: 1597.0
  use_zero: true         # false: simplified Gp(s) = b0/(s^2 + a1 s + a0)
  velocity_limit_rad_s: 6.0
  steady_state_ratio: 0.985   # holds 1-2 % short of the reference
  ticks_per_rev: 4096
  zero_ticks: 2048

sensors:
  ft:                    # Schunk Mini40 through the LTC1859 ADC
    calibration:         # volts -> [Fx Fy Fz Mx My Mz] (measured)
      - [-0.1,    0.0,      0.0,     3.1,     0.2,    -3.4  ]
      - [ 0.0,   -3.7,     -0.2,     1.8,     0.0,     0.0  ]
      - [ 5.667,  0.0,      6.0,     0.0,     6.0,     0.0  ]
      - [ 0.0,    0.0,      0.073,   0.0,    -0.0758,  0.0  ]
      - [-0.080,  0.0,      0.0436,  0.0,     0.0436,  0.0  ]
      - [ 0.0,   -0.04367,  0.0,    -0.0436,  0.0022, -0.043]
    adc_range_v: 10.24   # channel volts beyond this cannot come from the ADC
    ticks_min: 0
    ticks_max: 4095
    mounting:            # R_AS: sensor axes in A (signed permutation)
      - [1, 0, 0]
      - [0, 1, 0]
      - [0, 0, 1]
    noise_std: [0.005, 0.005, 0.01, 0.001, 0.001, 0.001]   # datasheet resolution
    range: [20, 20, 60, 1, 1, 1]
    rate_hz: 77.0
    latency_s: 0.010     # frame stamp minus sampling instant
  mocap:
    rate_hz: 100.0
    noise_std_m: 0.001
    noise_std_rad: 0.002
    latency_s: 0.0065
    p_BM_m: [0.0, 0.0, 0.0]
    max_gap_s: 0.05      # no pose is interpolated across longer gaps
    outlier_sigmas: 6.0  # outlier gate: noise sigmas beyond the constant-velocity extrapolation ...
    max_accel_m_s2: 10.0           # ... plus what these accelerations allow (above the
    max_angular_accel_rad_s2: 150.0  # BlueROV2's 7.3 m/s² and 100 rad/s²); 0 sigmas: off
  imu:
    rate_hz: 100.0
    attitude_variance_rad2: 1.5e-5
    gyro_noise_std_rad_s: 0.002
    accel_noise_std_m_s2: 0.02
    gyro_bias_walk_rad_s2: 1.0e-5
    accel_bias_walk_m_s3: 1.0e-4
  depth:
    rate_hz: 20.0
    variance_m2: 1.5e-5
  max_stream_offset_s: 0.1   # streams starting or ending further apart are reported

decoder:
  bias_samples: 50       # first valid frames averaged for the zero (rod at rest)
  on_reset: keep_bias    # keep_bias | rezero
  filter: none           # none | first_order
  cutoff_hz: 10.0
  spike_fraction: 0.05   # offline FT spike gate, a fraction of sensors.ft.range; 0: off

model:                   # effect switches (SYSTEM.md §10) the estimator models
  stiffness_scale:   {enabled: false, value: 1.0}
  tip_sphere_radius: {enabled: true,  value: 0.0}
  large_deflection:  {enabled: true,  value: 0.0}
  quadratic_drag:    {enabled: true,  value: 0.0}
  added_mass:        {enabled: true,  value: 0.0}
  higher_modes:      {enabled: false, value: 3}
  shaft_contact:     {enabled: false, value: 0.0}
  contact_friction:  {enabled: false, value: 0.3}
  motor_backlash:    {enabled: false, value: 0.00436}

contact:                 # detection and localisation
  on_sigma: 5.0          # contact when |Γ − Γ_free| > on_sigma · σ ...
  off_sigma: 2.5         # ... and until it falls below off_sigma · σ
  free_model_rel_std: 0.1      # relative uncertainty of the free-rod moment
  free_model_abs_std_N_m: 0.0005
  min_tap_frames: 2
  time_offset_s: 0.0     # haptic vs mocap, on top of sensors.ft.latency_s
  time_offset_std_s: 0.001
  pose_half_window_s: 0.15     # mocap smoother half-width; 0 interpolates
  refine_taps: true
  stiffness_rel_std: 0.01
  shaft_distance_ratio: 0.85
  wall_memory_s: 5.0
  wall_tilt_std_rad: 0.0 # prior tilt of the wall normal out of the sweep plane
  # Plausibility gates of the contact filter (contact/contact_estimator.h)
  theta_gate_sigma: 8.0         # encoder glitch: innovation beyond 8 σ of the θ prediction
  max_deflection_rad: 0.35      # bounds the moment step: c (ω_n ψ_max + θ̇_max) Δt + 6 σ
  reinit_after_rejections: 3    # refused samples in a row that restart the filter
  max_frame_gap_s: 0.5          # an interval ≤ 0 or above this restarts the filter
  track_ft_bias: true           # the FT moment zero's drift as a filter state
  ft_bias_rate_prior_N_m_s: 0.002   # prior std of the drift rate
  ft_bias_rate_walk: 1.0e-5     # random walk of the drift rate (N·m/s per √s)
  servo_drive: false     # free rod driven by the servo loop (docs/detection.md)
  model_ft_zero: false   # b starts from the free rod's share of the decoder's zero (docs/detection.md)
  held_line_test: false  # a tap kept only if its first frames follow a held tip's moment-angle line (docs/detection.md)

estimation:
  calibration:             # self-calibration of the batch smoother (reconstruct --poses batch)
    states: none           # none, all or a list: stiffness_scale,encoder_offset,ft_bias_drift,time_offset,mocap_lever_arm
    stiffness_scale_prior: 1.0       # c_true / c, a correction to model.stiffness_scale
    stiffness_scale_std: 0.1
    encoder_offset_prior_rad: 0.0    # a correction to motor.zero_ticks
    encoder_offset_std_rad: 0.005    # a zero set by hand: ~3 ticks
    time_offset_prior_s: 0.0         # extra haptic delay, a correction to contact.time_offset_s
    time_offset_std_s: 0.02
    lever_arm_std_m: 0.1             # per axis, about sensors.mocap.p_BM_m
    ft_bias_prior_N_m: 0.0           # Mz zero left at the start
    ft_bias_std_N_m: 0.001
    ft_bias_walk_N_m_sqrt_s: 2.0e-4  # random walk of the Mz zero
    ft_bias_knot_interval_s: 2.0
    observable_std_ratio: 0.5        # observed when σ ≤ this × prior σ
