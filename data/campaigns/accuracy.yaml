# Reconstruction accuracy over walls × seeds × noise levels: simulate each
# log, reconstruct it (mocap poses, the default), collect the accuracy block
# of reconstruct's summary.json. 5 walls × 4 seeds × 3 noise levels = 60 runs.
#   feeler campaign run data/campaigns/accuracy.yaml -o out/accuracy --jobs 2
#   feeler campaign merge out/accuracy
name: accuracy
description: contact and map accuracy across walls, seeds and FT noise
scenarios: [pool_wall, corner, pillar, corrugated, mesh_wall]
seeds: {first: 1, count: 4}
duration_s: 40
configs:
  # The FT noise of data/config/bluerov2_antenna.yaml (datasheet resolution),
  # twice and four times it; the reconstruction is told the same noise.
  - name: ft_noise_x1
  - name: ft_noise_x2
    set: ["sensors.ft.noise_std=[0.01,0.01,0.02,0.002,0.002,0.002]"]
  - name: ft_noise_x4
    set: ["sensors.ft.noise_std=[0.02,0.02,0.04,0.004,0.004,0.004]"]
steps:
  - simulate
  - verb: reconstruct
    args: [--no-report]
figures:
  contact_rms_m: reconstruct:accuracy.contact_error_rms_m
  contact_p95_m: reconstruct:accuracy.contact_error_p95_m
  precision: reconstruct:accuracy.detection_precision
  recall: reconstruct:accuracy.detection_recall
  map_rms_m: reconstruct:accuracy.surface_error_rms_m
  completeness: reconstruct:accuracy.completeness
  trajectory_rms_m: reconstruct:accuracy.trajectory_error_rms_m
  nees_in_95_bounds: reconstruct:accuracy.nees_in_95_bounds
