name: course
description: Waypoints past two obstacles (60 mm, 30 mm), up onto a 50 mm platform, down off it, then over a 100 mm ramp (10 deg up and down); the robot faces its track (turn mode) so the camera sees the terrain ahead.
duration_s: 78
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
config: {guidance.walk_mode: turn}
terrain:
  # east, y = 0: a 60 mm box under the right legs and a 30 mm box under the left legs, laid out
  # across y as in two-obstacles (under the outer tracks of either robot)
  - {type: box, center_m: [0.75, -0.245, 0.03], size_m: [0.39, 0.11, 0.06]}
  - {type: box, center_m: [0.75, 0.20, 0.015], size_m: [0.39, 0.20, 0.03]}
  # a 50 mm platform: up at x = 1.425 (east; between the default robot's touchdowns at 1.36 and
  # 1.49: at 1.5 its legs 2 and 6 landed on the edge), the turn north on it, down at y = 0.8 (north)
  - {type: box, center_m: [2.1625, 0.15, 0.025], size_m: [1.475, 1.3, 0.05]}
  # west, y = 1.5: up 10 deg from x = 1.7 (rising towards -x) to a 100 mm plateau at x = 1.133,
  # plateau to x = 0.7, down 10 deg to the floor at x = 0.133
  - {type: ramp, axis: -x, start_x_m: 1.7, length_m: 1.0, width_m: 0.9, y_m: 1.5, angle_deg: 10, top_m: 0.1}
  - {type: ramp, axis: x, start_x_m: 0.1329, length_m: 0.5671, width_m: 0.9, y_m: 1.5, angle_deg: 10, top_m: 0.1}
waypoints: [[2.2, 0.0], [2.2, 1.5], [-0.2, 1.5]]
