name: step-up
description: Walk straight at 0.1 m/s onto a 50 mm platform across the path; leg 6 (front left) steps onto it at its third step (paper Fig. 11-12), after leg 1 (the front leg of the default robot, the front right of config/phantomx.yaml).
duration_s: 20
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain:
  # the edge at x = 0.667, between both robots' touchdowns: the hexagon's legs land at 0.53-0.61
  # and 0.73-0.80 (leg 6: 0.567 its 2nd step, 0.763 its 3rd), the PhantomX's nearest at 0.63
  # (leg 6's 2nd) and 0.70 (30 mm and more off); leg 1 is on first, at its 3rd step, on either
  - {type: box, center_m: [1.791, 0.0, 0.025], size_m: [2.248, 1.0, 0.05]}
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 0.0, yaw_rate_dps: 0.0}
