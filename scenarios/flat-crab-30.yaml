name: flat-crab-30
description: Walk at 0.1 m/s with a 30 deg crab angle (forward-left), body yaw held.
duration_s: 20
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain: []
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 30.0, yaw_rate_dps: 0.0}
