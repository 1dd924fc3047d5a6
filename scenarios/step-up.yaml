name: step-up
description: Walk straight at 0.1 m/s onto a 50 mm platform across the path; leg 6 (front left) is the first foot on it, at its third step (paper Fig. 11-12).
duration_s: 20
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain:
  # the edge at x = 0.752: leg 6 lands at 0.63 (its 2nd step) and 0.82 (its 3rd); the
  # touchdowns nearest to the edge are leg 1's at 0.72 and leg 4's at 0.78 (30 mm off)
  - {type: box, center_m: [1.876, 0.0, 0.025], size_m: [2.248, 1.0, 0.05]}
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 0.0, yaw_rate_dps: 0.0}
