name: rubble
description: Walk straight at 0.1 m/s through a field of 40 random boxes 10-40 mm high (seeded).
duration_s: 20
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain:
  - {type: rubble, seed: 3, count: 40, area_m: [[0.5, -0.4], [2.3, 0.4]], size_m: [0.05, 0.12], height_m: [0.01, 0.04]}
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 0.0, yaw_rate_dps: 0.0}
