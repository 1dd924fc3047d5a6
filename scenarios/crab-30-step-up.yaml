name: crab-30-step-up
description: Walk at 0.1 m/s with a 30 deg crab angle (forward-left) onto a 30 mm platform across the path; beyond the camera's cover guidance first turns the body toward the walking direction.
duration_s: 20
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain:
  # the edge at x = 0.75, met obliquely (30 deg); wide in y, so the walk never leaves it
  - {type: box, center_m: [2.0, 1.5, 0.015], size_m: [2.5, 5.0, 0.03]}
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 30.0, yaw_rate_dps: 0.0}
