name: bench_motor_aprbs
description: motor identification in air, fixed base; APRBS references between -0.3 and 0.3 rad
setup: bench
medium: air
duration_s: 120
seed: 13
has_wall: false
motor:
  type: aprbs
  command_rate_hz: 200
  aprbs_min_level_rad: -0.3
  aprbs_max_level_rad: 0.3
  aprbs_min_hold_s: 0.05
  aprbs_max_hold_s: 0.6
