name: ramp
description: Walk up a 10 deg ramp to a 100 mm plateau and down a 10 deg ramp on the other side.
duration_s: 42
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain:
  # up: 0.567 m of 10 deg slope from x = 0.6, then the plateau to x = 1.77
  - {type: ramp, axis: x, start_x_m: 0.6, length_m: 1.17, width_m: 1.5, angle_deg: 10, top_m: 0.1}
  # down: 10 deg from the plateau's end at x = 1.77 to the floor at x = 2.337
  - {type: ramp, axis: -x, start_x_m: 2.3371, length_m: 0.5671, width_m: 1.5, angle_deg: 10, top_m: 0.1}
waypoints: [[3.2, 0.0]]
