name: stairs
description: Walk straight at 0.1 m/s up three 40 mm steps (450 mm treads), over a 450 mm landing and down three 40 mm steps.
duration_s: 42
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain:
  # nested boxes: step edges up at x = 0.6, 1.05, 1.5 and down at 1.95, 2.4, 2.85; a tread is
  # longer than the robot's stance, so its feet never stand more than one step apart
  - {type: box, center_m: [1.725, 0.0, 0.02], size_m: [2.25, 1.0, 0.04]}
  - {type: box, center_m: [1.725, 0.0, 0.06], size_m: [1.35, 1.0, 0.04]}
  - {type: box, center_m: [1.725, 0.0, 0.1], size_m: [0.45, 1.0, 0.04]}
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 0.0, yaw_rate_dps: 0.0}
