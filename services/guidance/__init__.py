"""Guidance controller (paper sec. 3.3): LPS and IMU -> walking speed, crab angle, yaw rate."""
