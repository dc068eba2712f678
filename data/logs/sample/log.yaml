format_version: 1
setup: mission
medium: water
config: bluerov2_antenna.yaml
description: "simulated: pool_wall - planar pool wall at x = 1 m; two passes along it at 0.5 m and 0.9 m depth, tapping sweep on the right (seed 1)"
