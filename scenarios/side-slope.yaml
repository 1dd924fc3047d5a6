name: side-slope
description: Walk 3 m along an 8 deg slope that rises to the robot's left.
duration_s: 36
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain:
  # rises towards +y from y = -0.7 at 8 deg; 4 m long along x; the robot starts mid-slope
  - {type: ramp, axis: y, start_y_m: -0.7, length_m: 1.4, width_m: 4.4, x_m: 1.6, angle_deg: 8, top_m: 0.4}
waypoints: [[3.0, 0.0]]
