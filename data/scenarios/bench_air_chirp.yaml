name: bench_air_chirp
description: antenna on the FT sensor in air, fixed base; a release test (finger held 1-2 s) then a logarithmic chirp
setup: bench
medium: air
duration_s: 60
seed: 11
has_wall: false
motor:
  type: chirp
  chirp_sweep: logarithmic
  chirp_amplitude_rad: 0.01
  chirp_start_hz: 0.5
  chirp_end_hz: 20.0
  release_psi_rad: 0.05
