name: step-down
description: Walk straight at 0.1 m/s off the end of a 50 mm platform onto the floor; leg 1 steps down first, at its fourth step, leg 6 at its fourth, on either robot.
duration_s: 20
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain:
  # the edge at x = 0.86, between both robots' touchdowns: the hexagon's at 0.80 and 0.92
  # nearest (60 mm off), the PhantomX's at 0.824 and 0.893 (33 mm and more). Not step-up's
  # 0.667: there the front leg that steps down first lowers the body while its neighbours'
  # swings, still planned onto the platform, touch down early at its edge (foothold error
  # 19 mm rms, 97 max)
  - {type: box, center_m: [-0.07, 0.0, 0.025], size_m: [1.86, 1.0, 0.05]}
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 0.0, yaw_rate_dps: 0.0}
