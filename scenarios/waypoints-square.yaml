name: waypoints-square
description: Follow a 2 m square of waypoints on a flat floor (guidance, crab mode, yaw held).
duration_s: 95
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain: []
waypoints: [[2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]]
