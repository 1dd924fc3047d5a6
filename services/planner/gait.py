"""Tripod gait timing (paper eq. 1): which legs swing, how fast the steps go, the speed ramp.

    stride (one gait cycle, T_stride = 1 / f)
    |<------- step k (odd) ------->|<------ step k+1 (even) ----->|
    | tripod A = 1,3,5 swings      | tripod B = 2,4,6 swings      |
    | tripod B supports            | tripod A supports            |
    phase 0                       0.5                             1

Duty factor beta = T_support / T_stride = 0.5, so a step (one tripod's swing, the other's
support) lasts T_support = T_stride / 2 and the step progress s runs at ds/dt = 2 f.

Eq. 1, v = S_s / (beta T_stride), fixes the stride time from the speed at a constant step size.
Generalised to turning: a foot slides at |v + omega x p| during support; the fastest one covers
the step size S_s in T_support, so f = u_max / (2 S_s). Decisions on the clamp:
- above gait.max_step_frequency_hz the step would have to grow beyond S_s, out of the legs'
  reach: `reachable_twist` scales the whole command down instead (at most 2 f_max S_s for the
  fastest foot), so the step size never exceeds S_s;
- below f_min = max_step_frequency_hz / 3 (0.5 Hz by default, the full step at 0.1 m/s) the
  step shrinks instead (S = u / 2 f_min), so that a step started at a crawl (the first step of
  the speed ramp, the steps of a stop) still ends in finite time.

    step size ^
          S_s |          .______________.   f = u / (2 S_s)
              |        /                |   (the twist is capped beyond)
              |      /  f = f_min,      |
              |    /    the step shrinks|
              +---------|---------------|------> fastest foot speed u
                   2 f_min S_s     2 f_max S_s
"""

from __future__ import annotations

import numpy as np

from shared.config import Gait
from shared.geometry import TRIPOD_A, TRIPOD_B

MIN_FREQUENCY_FRACTION = 1.0 / 3.0  # f_min = this x gait.max_step_frequency_hz (see above)


def swing_tripod(step_index: int) -> tuple[int, ...]:
    """Legs that swing in step `step_index` (counted from 1): tripod A on odd steps."""
    return TRIPOD_A if step_index % 2 == 1 else TRIPOD_B


def support_tripod(step_index: int) -> tuple[int, ...]:
    """Legs that support in step `step_index`: the other tripod."""
    return TRIPOD_B if step_index % 2 == 1 else TRIPOD_A


def limited_twist(speed: float, crab: float, yaw_rate: float, gait: Gait) -> np.ndarray:
    """(vx, vy, omega) body-frame twist of a motion command, within max_speed_mps and
    max_yaw_rate_dps. The crab angle is counter-clockwise from body +x."""
    s = float(np.clip(speed, -gait.max_speed_mps, gait.max_speed_mps))
    w_max = np.radians(gait.max_yaw_rate_dps)
    return np.array([s * np.cos(crab), s * np.sin(crab), float(np.clip(yaw_rate, -w_max, w_max))])


def foot_speeds(twist: np.ndarray, feet_xy: np.ndarray) -> np.ndarray:
    """(n,) speed of each planted foot in the body frame, |v + omega x p|."""
    omega_x_p = twist[2] * np.column_stack([-feet_xy[:, 1], feet_xy[:, 0]])
    return np.linalg.norm(twist[:2] + omega_x_p, axis=1)


def reachable_twist(twist: np.ndarray, feet_xy: np.ndarray, gait: Gait) -> np.ndarray:
    """The twist scaled down (direction and turn ratio kept) until the fastest foot needs at
    most max_step_frequency_hz at the full step size."""
    u = float(np.max(foot_speeds(twist, feet_xy)))
    cap = 2.0 * gait.max_step_frequency_hz * gait.step_size_m
    return twist * (cap / u) if u > cap else twist


def step_frequency(fastest_foot_speed: float, gait: Gait) -> tuple[float, float]:
    """(stride frequency f in Hz, step size in m) for the fastest support foot's speed (eq. 1:
    T_support = S_s / u, f = 1 / (2 T_support)), clamped to [f_min, f_max] (module docstring;
    a `reachable_twist` never needs more than f_max)."""
    f_max = gait.max_step_frequency_hz
    f = float(np.clip(fastest_foot_speed / (2.0 * gait.step_size_m), min_frequency(gait), f_max))
    return f, fastest_foot_speed / (2.0 * f)


def min_frequency(gait: Gait) -> float:
    """f_min of the clamp (see the module docstring)."""
    return MIN_FREQUENCY_FRACTION * gait.max_step_frequency_hz


def yaw_acceleration(accel_mps2: float, feet_xy: np.ndarray) -> float:
    """Yaw-rate ramp (rad/s^2) for a speed ramp of `accel_mps2`: the outermost foot's speed
    changes by at most that much."""
    return accel_mps2 / float(np.max(np.linalg.norm(feet_xy, axis=1)))


def ramp_twist(
    current: np.ndarray, target: np.ndarray, dt: float, accel: float, yaw_accel: float
) -> np.ndarray:
    """Move the twist toward `target` for a smooth start and stop: the velocity vector by at
    most accel dt (so a change of crab angle is ramped too), the yaw rate by yaw_accel dt.
    A negative or non-finite step is none (the twist stays)."""
    dv = target[:2] - current[:2]
    n = float(np.linalg.norm(dv))
    step, yaw_step = (max(x * dt, 0.0) if np.isfinite(x * dt) else 0.0 for x in (accel, yaw_accel))
    v = target[:2] if n <= step else current[:2] + dv * (step / n)
    w = current[2] + float(np.clip(target[2] - current[2], -yaw_step, yaw_step))
    return np.array([v[0], v[1], w])
