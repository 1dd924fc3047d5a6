name: stairs
description: Walk straight at 0.1 m/s up three 40 mm steps (450 mm treads) onto a landing.
duration_s: 28
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain:
  # nested boxes, step edges at x = 0.6, 1.05, 1.5; a tread is longer than the robot's
  # stance, so its feet never stand more than one step apart
  - {type: box, center_m: [1.8, 0.0, 0.02], size_m: [2.4, 1.0, 0.04]}
  - {type: box, center_m: [2.025, 0.0, 0.06], size_m: [1.95, 1.0, 0.04]}
  - {type: box, center_m: [2.25, 0.0, 0.1], size_m: [1.5, 1.0, 0.04]}
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 0.0, yaw_rate_dps: 0.0}
