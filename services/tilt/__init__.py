"""Body tilt controller (paper sec. 3.4): IMU roll and pitch -> roll and pitch commands."""
