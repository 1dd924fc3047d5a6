name: flat-turn
description: Turn in place at 15 deg/s for 6 s (90 deg), then walk straight at 0.1 m/s.
duration_s: 16
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain: []
commands:
  - {t_s: 0.0, speed_mps: 0.0, crab_deg: 0.0, yaw_rate_dps: 15.0}
  - {t_s: 6.0, speed_mps: 0.1, crab_deg: 0.0, yaw_rate_dps: 0.0}
