"""Body tilt controller core (paper sec. 3.4): pure numpy, no I/O.

A PI controller per axis (roll, pitch) on the attitude error e = desired - measured (IMU), with
conditional-integration anti-windup and a defined behaviour on a stale IMU. The plant and the
stale-IMU states: README.md; decisions: docs/decisions.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from shared.config import TiltGains


def apply_deadband(error: np.ndarray, deadband: float) -> np.ndarray:
    """Errors (rad) within +-`deadband` (rad) count as zero; beyond it the error is shifted by
    the deadband, so the command has no jump at its edge."""
    return np.sign(error) * np.maximum(np.abs(error) - deadband, 0.0)


def pi_step(
    integral: np.ndarray, error: np.ndarray, dt: float, gains: TiltGains
) -> tuple[np.ndarray, np.ndarray]:
    """One PI step of `dt` (s) on the deadbanded (2,) `error` (rad), from `integral` (rad):
    command = kp e + integral, both within +-max_deg. The integrator moves only until the
    output meets the saturation, never past it; one already beyond is held (README.md).
    Returns (command, integral), rad."""
    limit = math.radians(gains.max_deg)
    e = apply_deadband(error, math.radians(gains.deadband_deg))
    p = gains.kp * e
    candidate = integral + gains.ki * dt * e
    upper = np.maximum(limit - p, integral)
    lower = np.minimum(-limit - p, integral)
    integral = np.clip(np.clip(candidate, lower, upper), -limit, limit)
    return np.clip(p + integral, -limit, limit), integral


def ease_to_zero(command: np.ndarray, max_step: float) -> np.ndarray:
    """Move each axis of `command` (rad) towards zero by at most `max_step` (rad)."""
    return np.sign(command) * np.maximum(np.abs(command) - max_step, 0.0)


class TiltState(Enum):
    """What the tilt controller does this tick."""

    WAITING = "waiting"  # no IMU ever: zero command
    ACTIVE = "active"  # fresh IMU: PI on the attitude error
    HOLDING = "holding"  # IMU stale for at most tilt.stale_hold_s: hold the last command
    EASING = "easing"  # stale longer: ease the command to zero at tilt.ease_rate_dps
    DISABLED = "disabled"  # stale and eased to zero: no tilt until the IMU returns


@dataclass(frozen=True)
class TiltOutput:
    command: np.ndarray  # (2,) roll, pitch (rad), within +-tilt.max_deg
    state: TiltState


class TiltController:
    """PI body tilt controller with a defined behaviour on a stale IMU (sec. 3.4)."""

    def __init__(self, gains: TiltGains, desired: np.ndarray, max_dt_s: float) -> None:
        """`desired` (roll, pitch) rad; `max_dt_s` (s) caps one integration step (a longer gap
        between IMU samples means the IMU was stale, not that the error lasted that long)."""
        self._gains = gains
        self._desired = np.asarray(desired, dtype=float)
        self._max_dt = max_dt_s
        self._integral = np.zeros(2)
        self._command = np.zeros(2)
        self._state = TiltState.WAITING
        self._last_stamp: float | None = None
        self._last_active: float | None = None

    def update(self, stamp: float, attitude: tuple[float, float] | None) -> TiltOutput:
        """One tick at bus time `stamp` (s); `attitude` = measured (roll, pitch) rad, None if the
        IMU is stale or missing."""
        dt = 0.0 if self._last_stamp is None else max(stamp - self._last_stamp, 0.0)
        self._last_stamp = stamp
        if attitude is not None:
            self._track(np.asarray(attitude, dtype=float), min(dt, self._max_dt))
            self._last_active = stamp
        elif self._last_active is not None:
            self._stale(stamp - self._last_active, dt)
        return TiltOutput(self._command.copy(), self._state)

    def _track(self, attitude: np.ndarray, dt: float) -> None:
        error = self._desired - attitude
        self._command, self._integral = pi_step(self._integral, error, dt, self._gains)
        self._state = TiltState.ACTIVE

    def _stale(self, stale_for: float, dt: float) -> None:
        easing_for = stale_for - self._gains.stale_hold_s
        if easing_for <= 0.0:
            self._state = TiltState.HOLDING
            return
        # Ease only for the part of this tick past the hold, so the timing is tick-exact.
        step = math.radians(self._gains.ease_rate_dps) * min(dt, easing_for)
        eased = ease_to_zero(self._command, step)
        # The integrator shrinks in proportion: both reach zero together, and a returning IMU
        # resumes the PI from the command in force.
        held = np.abs(self._command)
        self._integral *= np.divide(np.abs(eased), held, out=np.zeros(2), where=held > 0)
        self._command = eased
        self._state = TiltState.EASING if np.any(self._command) else TiltState.DISABLED
