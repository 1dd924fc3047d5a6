name: waypoints-square
description: Follow a 2 m square of waypoints on a flat floor (guidance in its default, the paper's turn mode, turning in place at each corner).
duration_s: 115
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain: []
waypoints: [[2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]]
