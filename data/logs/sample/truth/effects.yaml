stiffness_scale:
  enabled: false
  value: 1
tip_sphere_radius:
  enabled: true
  value: 0
large_deflection:
  enabled: true
  value: 0
quadratic_drag:
  enabled: true
  value: 0
added_mass:
  enabled: true
  value: 0
higher_modes:
  enabled: false
  value: 3
shaft_contact:
  enabled: false
  value: 0
contact_friction:
  enabled: false
  value: 0.3
motor_backlash:
  enabled: false
  value: 0.00436
encoder_offset:
  enabled: false
  value: 5
ft_bias_drift:
  enabled: false
  value: 0.0001
time_offset:
  enabled: false
  value: 0.02
mocap_lever_arm:
  enabled: false
  value: 0
lever_arm_m: [0.05, 0, 0.15]
