name: bench_water_chirp
description: antenna on the FT sensor in water, fixed base; a release test (finger held 1-2 s) then a logarithmic chirp
setup: bench
medium: water
duration_s: 60
seed: 12
has_wall: false
motor:
  type: chirp
  chirp_sweep: logarithmic
  chirp_amplitude_rad: 0.05
  chirp_start_hz: 0.5
  chirp_end_hz: 20.0
  release_psi_rad: 0.05
