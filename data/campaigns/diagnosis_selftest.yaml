# The diagnosis self-test: every effect of SYSTEM.md §10 injected into the
# scenarios whose excitation shows it, at ≥ 10 parameter draws (switch-only
# effects: 10 seeds), plus 29 logs with no effect; each log is diagnosed from
# the model that lacks the effect (the default configuration with that
# effect's switch off where the default has it on). Draw d of an effect uses
# seed + 1000·d, so the draws have independent noise. The diagnosis's
# candidates are the §10 effects it can replay plus two parameters that
# compete with the stiffness on the bench (tip_mass, in air only, and
# rod_length): those two are not §10 ids, so they enter as losers only
# (test/diagnosis: a heavier tip on the air chirp is named tip_mass).
# shaft_contact has no candidate; contact_friction is seen by the
# contact-force channel where the tip slips along the wall (μ up to 0.45 on
# pool_wall and corner; at 0.6 the tip sticks and the log reads "not
# observable"), and higher_modes is fitted only on a stream whose Nyquist
# frequency lies above the second mode's (the 200 Hz bench entries;
# docs/diagnosis.md says why); the other runs show what they are taken for.
#   feeler campaign run data/campaigns/diagnosis_selftest.yaml -o out/selftest --jobs 1
#   feeler campaign merge out/selftest     # confusion.csv, diagnosis.json, report.html
name: diagnosis_selftest
description: which effect, across parameter draws; false alarms on clean logs
duration_s: 20
seeds: [1]
effects:
  # Clean logs: the truth has what the default model has (tip sphere, large
  # deflection, drag, added mass), nothing else. 4 × 5 + 4 = 24 logs.
  - id: none
    scenarios: [pool_wall, corner, pillar, corrugated]
    seeds: {first: 101, count: 5}
  - id: none
    scenarios: [bench_air_chirp, bench_water_chirp]
    seeds: {first: 101, count: 2}
  - id: none                       # the held-command bench (backlash's excitation)
    scenarios: [bench_motor_aprbs]
    seeds: {first: 101, count: 5}

  # Parameters of the rod and the sensors (the default model has them at
  # their configured values).
  - id: stiffness_scale            # EI_true / EI_configured
    scenarios: [pool_wall, bench_air_chirp]
    values: [0.80, 0.85, 0.90, 0.94, 0.97, 1.03, 1.06, 1.10, 1.15, 1.25]
  - id: tip_sphere_radius          # the true radius (m); the model has no sphere
    scenarios: [pool_wall, pillar]
    range: [0.003, 0.012]
    count: 10
    process: [model.tip_sphere_radius.enabled=false]
  - id: encoder_offset             # true zero − zero_ticks (ticks)
    scenarios: [pool_wall, bench_air_chirp]
    values: [-20, -14, -9, -5, -2, 2, 5, 9, 14, 20]
  - id: ft_bias_drift              # Mz zero drift (N·m/s)
    scenarios: [pool_wall, bench_air_chirp]
    range: [2.0e-5, 2.0e-4]
    count: 10
  - id: time_offset                # haptic late (+) or early (−), s
    scenarios: [pool_wall, corner]
    values: [-0.04, -0.03, -0.02, -0.01, -0.005, 0.005, 0.01, 0.02, 0.03, 0.04]
  - id: mocap_lever_arm            # p_BM = (value, 0, 0.15) m; the model has none
    scenarios: [pool_wall, corner]
    range: [0.02, 0.20]
    count: 10
    simulate: [effects.mocap_lever_arm.enabled=true, "effects.lever_arm_m=[{value},0.0,0.15]"]
  # The lever arm where the ROV turns (calib_yaw: heading steps of ±0.17 rad
  # at up to 0.9 rad/s), seen through the IMU channels: p_BM = (value, 0.02,
  # 0.03) m. pool_wall and corner above hold the yaw, so there it is not
  # observable; z is not observable anywhere (the simulated ROV never rolls
  # or pitches) and is reported "n/o".
  - id: mocap_lever_arm
    scenarios: [calib_yaw]
    range: [0.04, 0.13]
    count: 10
    simulate: [effects.mocap_lever_arm.enabled=true, "effects.lever_arm_m=[{value},0.02,0.03]"]
  - id: none                       # the turning scenario without an effect
    scenarios: [calib_yaw]
    seeds: {first: 101, count: 5}

  # Mechanisms the default model contains: diagnosed with it switched off.
  - id: large_deflection           # no parameter: 10 seeds
    scenarios: [pool_wall]
    seeds: {first: 1, count: 10}
    process: [model.large_deflection.enabled=false]
  - id: quadratic_drag             # the rod's drag coefficient in the truth
    scenarios: [pool_wall, bench_water_chirp]
    range: [0.6, 2.0]
    count: 10
    simulate: [effects.quadratic_drag.enabled=true, "config.rod.drag_coefficient={value}"]
    process: [model.quadratic_drag.enabled=false]
  - id: added_mass                 # the rod's added-mass coefficient in the truth
    scenarios: [bench_water_chirp, pool_wall]
    range: [0.5, 1.5]
    count: 10
    simulate: [effects.added_mass.enabled=true, "config.rod.added_mass_coefficient={value}"]
    process: [model.added_mass.enabled=false]

  # Mechanisms outside the default model.
  - id: higher_modes               # modes of the modal model; at 77 Hz: not observable
    scenarios: [bench_air_chirp]
    values: [2, 3, 4, 5, 6, 7, 8]
    seeds: [1, 2]
  - id: higher_modes               # the bench's 200 Hz stream resolves the second mode
    scenarios: [bench_air_chirp, bench_water_chirp]
    seeds: {first: 1, count: 5}
    simulate: [effects.higher_modes.enabled=true, config.sensors.ft.rate_hz=200]
  - id: none                       # the same stream without them
    scenarios: [bench_air_chirp, bench_water_chirp]
    seeds: {first: 201, count: 5}
    simulate: [config.sensors.ft.rate_hz=200]
  - id: shaft_contact              # no parameter: 10 seeds on the thin pillar
    scenarios: [shaft_edge]
    seeds: {first: 1, count: 10}
  - id: contact_friction           # Coulomb μ at the tip (sticks above ≈ 0.5)
    scenarios: [pool_wall, corner]
    range: [0.1, 0.6]
    count: 10
  - id: motor_backlash             # dead band (rad)
    scenarios: [bench_motor_aprbs, pool_wall]
    range: [0.002, 0.02]
    count: 10
steps:
  - simulate
  - verb: diagnose
    args: [--model, default, --effects, all]
figures:
  top1_effect: diagnose:ranking.0.effect
  top1_closure: diagnose:ranking.0.closure
  significant_gap: diagnose:significant_gap
