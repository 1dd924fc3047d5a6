name: lps-dropout
description: Walk to a waypoint 3 m ahead; the LPS stops for 3 s mid-course (guidance stops, then resumes).
duration_s: 42
start: {x_m: 0.0, y_m: 0.0, yaw_deg: 0.0}
terrain: []
waypoints: [[3.0, 0.0]]
events:
  - {t_s: 12.0, type: lps_dropout, duration_s: 3.0}
