name: crab-60-step-up
description: Walk at 0.1 m/s with a 60 deg crab angle (forward-left) onto a 50 mm platform across the path; beyond the camera's cover guidance first turns the body toward the walking direction.
duration_s: 25
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain:
  # the edge at x = 0.5, met obliquely (60 deg); wide in y, so the walk never leaves it
  - {type: box, center_m: [1.75, 1.5, 0.025], size_m: [2.5, 5.0, 0.05]}
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 60.0, yaw_rate_dps: 0.0}
