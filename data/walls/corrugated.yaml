# Sheet piling: a vertical wall at x = 1 facing -x with a sinusoidal profile of
# 2 cm amplitude and 0.3 m wavelength along y.
type: corrugated
corrugated:
  point_m: [1.0, 0.0, 0.0]
  normal: [-1.0, 0.0, 0.0]
  along: [0.0, 1.0, 0.0]
  amplitude_m: 0.02
  wavelength_m: 0.3
  phase_rad: 0.0
extent:
  along_m: [-1.5, 1.5]
  z_m: [-2.0, 0.0]
  tolerance_m: 5.0e-5
