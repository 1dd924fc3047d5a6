"""Tripod gait timing (paper eq. 1): which legs swing, how fast the steps go, the speed ramp.

Duty factor 0.5: a step (one tripod's swing) lasts T_stride / 2. Eq. 1 at a constant step
size, generalised to turning (the fastest planted foot covers S_s per step), clamped to
[f_min, f_max]. Timing diagram and the clamp: README.md, "Gait timing".
"""

from __future__ import annotations

import numpy as np

from shared.config import Gait
from shared.geometry import TRIPOD_A, TRIPOD_B

DUTY_FACTOR = 0.5  # 1, beta = T_support / T_stride of the tripod gait (eq. 1): not a config key


def swing_tripod(step_index: int) -> tuple[int, ...]:
    """Legs that swing in step `step_index` (counted from 1): tripod A on odd steps."""
    return TRIPOD_A if step_index % 2 == 1 else TRIPOD_B


def support_tripod(step_index: int) -> tuple[int, ...]:
    """Legs that support in step `step_index`: the other tripod."""
    return TRIPOD_B if step_index % 2 == 1 else TRIPOD_A


def limited_twist(speed: float, crab: float, yaw_rate: float, gait: Gait) -> np.ndarray:
    """(vx, vy m/s, omega rad/s) body-frame twist of a motion command (`speed` m/s, `crab`
    rad CCW from body +x, `yaw_rate` rad/s), within max_speed_mps and max_yaw_rate_dps."""
    s = float(np.clip(speed, -gait.max_speed_mps, gait.max_speed_mps))
    w_max = np.radians(gait.max_yaw_rate_dps)
    return np.array([s * np.cos(crab), s * np.sin(crab), float(np.clip(yaw_rate, -w_max, w_max))])


def foot_speeds(twist: np.ndarray, feet_xy: np.ndarray) -> np.ndarray:
    """(n,) m/s, each planted foot's speed in the body frame, |v + omega x p|, for the twist
    (vx, vy, omega) and the (n, 2) body-frame feet (m)."""
    omega_x_p = twist[2] * np.column_stack([-feet_xy[:, 1], feet_xy[:, 0]])
    return np.linalg.norm(twist[:2] + omega_x_p, axis=1)


def reachable_twist(twist: np.ndarray, feet_xy: np.ndarray, gait: Gait) -> np.ndarray:
    """The twist scaled down (direction and turn ratio kept) until the fastest foot needs at
    most max_step_frequency_hz at the full step size: u_max <= 2 f_max S_s (eq. 1)."""
    u = float(np.max(foot_speeds(twist, feet_xy)))
    cap = 2.0 * gait.max_step_frequency_hz * gait.step_size_m
    return twist * (cap / u) if u > cap else twist


def step_frequency(fastest_foot_speed: float, gait: Gait) -> tuple[float, float]:
    """(stride frequency f in Hz, step size in m) for the fastest support foot's speed (m/s):
    eq. 1, f = beta u / S_s (u / (2 S_s)), clamped to [f_min, f_max]; the step is beta u / f."""
    f_max = gait.max_step_frequency_hz
    u = DUTY_FACTOR * fastest_foot_speed  # exact: beta is a power of two
    f = float(np.clip(u / gait.step_size_m, min_frequency(gait), f_max))
    return f, u / f


def min_frequency(gait: Gait) -> float:
    """f_min (Hz) of the clamp: gait.min_step_frequency_hz."""
    return gait.min_step_frequency_hz


def yaw_acceleration(accel_mps2: float, feet_xy: np.ndarray) -> float:
    """Yaw-rate ramp (rad/s^2) for a speed ramp of `accel_mps2` (m/s^2): the outermost of the
    (n, 2) body-frame feet (m) changes its speed by at most that much."""
    return accel_mps2 / float(np.max(np.linalg.norm(feet_xy, axis=1)))


def ramp_twist(
    current: np.ndarray, target: np.ndarray, dt: float, accel: float, yaw_accel: float
) -> np.ndarray:
    """The twist moved toward `target` over `dt` s: the velocity vector by at most accel dt
    (m/s; a crab change is ramped too), the yaw rate by yaw_accel dt (rad/s). A negative or
    non-finite step is none (the twist stays)."""
    dv = target[:2] - current[:2]
    n = float(np.linalg.norm(dv))
    step, yaw_step = (max(x * dt, 0.0) if np.isfinite(x * dt) else 0.0 for x in (accel, yaw_accel))
    v = target[:2] if n <= step else current[:2] + dv * (step / n)
    w = current[2] + float(np.clip(target[2] - current[2], -yaw_step, yaw_step))
    return np.array([v[0], v[1], w])
