name: two-obstacles
description: Walk straight at 0.1 m/s over two boxes, 60 mm slightly right and 30 mm slightly left of the path (paper Fig. 13-14). Default robot - leg 2 steps onto the high one first, leg 3 two steps later, leg 6 onto the low one, legs 1 and 4 stay on the floor; config/phantomx.yaml - leg 2 onto the high one, legs 6, 5 and 4 onto the low one, legs 1 and 3 stay on the floor.
duration_s: 20
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
# 60 mm + S_h is out of the PhantomX legs' reach from a 100 mm body (the tip rises to ~40 mm
# below the hips): it walks this course 20 mm higher; the hexagon's longer legs reach either way
config: {gait.body_height_m: 0.12}
terrain:
  # x 0.67 to 1.26 each, between the touchdowns of both robots (40 mm margins or more: the
  # hexagon lands at 0.764 and 1.165, the PhantomX at 0.63 and 1.221 nearest to the edges).
  # Right, y -0.30 to -0.19: under the hexagon's legs 2 and 3 (y -0.247), the PhantomX's leg 2
  # (y -0.23); clear of the tracks at y 0 (hexagon's legs 1, 4) and -0.15 (PhantomX's 1, 3)
  - {type: box, center_m: [0.965, -0.245, 0.03], size_m: [0.59, 0.11, 0.06]}
  # left, y 0.10 to 0.30: under the hexagon's legs 5 and 6 (y 0.247), the PhantomX's 4, 5, 6
  - {type: box, center_m: [0.965, 0.20, 0.015], size_m: [0.59, 0.20, 0.03]}
commands:
  - {t_s: 0.0, speed_mps: 0.1, crab_deg: 0.0, yaw_rate_dps: 0.0}
