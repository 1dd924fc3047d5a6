name: flat-straight
description: Walk straight ahead at 0.1 m/s on a flat floor (the default scenario).
duration_s: 20
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain: []
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 0.0, yaw_rate_dps: 0.0}
