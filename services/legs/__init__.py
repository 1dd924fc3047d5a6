"""Leg motion controller (paper sec. 3.2, eq. 15): foot targets and tilt -> joint commands."""
