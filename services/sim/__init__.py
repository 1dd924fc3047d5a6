"""The pybullet simulator service: physics, sensors and ground truth (`python -m services.sim`).

Pure cores: `model` (URDF from the robot config), `terrain` (scenario terrain and its true
height), `sensors` (IMU, LPS and depth camera models), `truth` (touchdown and swing collision
detection). `world` wraps pybullet; `node` wires it all to the bus.
"""
