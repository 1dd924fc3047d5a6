"""The time step of a tick, as the cores that integrate over it accept it.

A period comes from the bus (`Clock.period_s`): decode bounds it, and each core bounds it
again, to what its own invariants survive (a negative step turned the legs' rate limit into a
jump past the joint limits; issue 9).
"""

from __future__ import annotations

import math

from shared.config import RobotConfig

MAX_PERIODS = 2.0  # a tick integrates at most this many configured control periods


def clamp_dt(cfg: RobotConfig, dt: float) -> float:
    """`dt` (s) within [0, MAX_PERIODS x the configured control period]; 0 if not finite.
    A longer tick (a late hardware clock) moves as far as two periods: the rest is a stall,
    not motion to catch up on."""
    if not math.isfinite(dt):
        return 0.0
    return min(max(dt, 0.0), MAX_PERIODS * cfg.control_period_s)
