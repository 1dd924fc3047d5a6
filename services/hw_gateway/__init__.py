"""Hardware gateway: the real robot (Teensy servos, Marvelmind LPS and IMU, RealSense depth)
on the bus with the simulator's keys."""
