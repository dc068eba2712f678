format_version: 1
setup: bench
medium: air
config: bluerov2_antenna.yaml
description: hand-made sample, fixed base sweeping against a flat stop beyond theta = 0.35 rad (scripts/make_sample_log.py)
