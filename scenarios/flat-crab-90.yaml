name: flat-crab-90
description: Walk sideways to the left at 0.1 m/s (crab angle 90 deg), body yaw held.
duration_s: 20
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain: []
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 90.0, yaw_rate_dps: 0.0}
