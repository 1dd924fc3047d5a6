name: step-down
description: Walk straight at 0.1 m/s off the end of a 50 mm platform onto the floor; leg 1 steps down first and leg 6 at its third step, on either robot.
duration_s: 20
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain:
  # the edge at x = 0.667 as in step-up: no touchdown within 30 mm of it
  - {type: box, center_m: [-0.1665, 0.0, 0.025], size_m: [1.667, 1.0, 0.05]}
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 0.0, yaw_rate_dps: 0.0}
