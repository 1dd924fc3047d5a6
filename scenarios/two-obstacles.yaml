name: two-obstacles
description: Walk straight at 0.1 m/s over two boxes, 60 mm slightly right and 30 mm slightly left of the path (paper Fig. 13-14); leg 2 steps onto the high one, legs 6 and 4 onto the low one, legs 1, 3 and 5 stay on the floor.
duration_s: 20
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
# 60 mm + S_h is out of the legs' reach from a 100 mm body (the tip rises to ~40 mm below the
# hips): the robot walks this course 20 mm higher
config: {gait.body_height_m: 0.12}
terrain:
  # x 0.71 to 1.10 each, between the touchdowns of their legs (80 mm margins). Right, under
  # leg 2's track (y -0.23) only: legs 1 and 3 share one track (y -0.15), so no box can
  # hold leg 3 and not leg 1; the camera's view of the inner tracks stays clear of it.
  - {type: box, center_m: [0.905, -0.245, 0.03], size_m: [0.39, 0.11, 0.06]}
  # left, under the track of legs 6 and 4 (y 0.15), inside leg 5's (y 0.23)
  - {type: box, center_m: [0.905, 0.14, 0.015], size_m: [0.39, 0.08, 0.03]}
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 0.0, yaw_rate_dps: 0.0}
