name: bench_air_jitter
description: antenna on the FT sensor in air, fixed base, the rod's first two bending modes; a release test then a logarithmic chirp up to 0.45 x a 200 Hz stream (run with --set config.sensors.ft.rate_hz=200), frame intervals with 1.25 ms jitter, references at 1 kHz
setup: bench
medium: air
duration_s: 40
seed: 14
has_wall: false
motor:
  type: chirp
  command_rate_hz: 1000
  chirp_sweep: logarithmic
  chirp_amplitude_rad: 0.03
  chirp_start_hz: 0.5
  chirp_end_hz: 90.0
  release_psi_rad: 0.05
sensors:
  haptic_jitter_std_s: 0.00125
effects:
  higher_modes: {enabled: true, value: 3}
