"""Stride points (paper eqs. 2-4) and the support motion of planted feet, in the body frame.

Touchdown T = N + (S_s/2) d, lift-off L = N - (S_s/2) d (d = (cos psi, sin psi), psi CCW from
+x, N the neutral foot): the support runs T -> N -> L, the swing L -> T. Generalised to turning
by the exact rigid motion. Derivation and frame diagram: README.md, "Stride points".
"""

from __future__ import annotations

import numpy as np

from services.planner.plane import rot2

_SERIES_BELOW = 1e-4  # turn per interval (rad) below which the series is exact to 1e-18


def body_displacement(v: np.ndarray, omega: float, dt: float) -> np.ndarray:
    """(2,) m, the body's displacement over `dt` (s) at constant body-frame velocity `v` (2,)
    m/s and yaw rate `omega` (rad/s), in the body frame at the start: integral_0^dt R(omega t)
    v dt (README.md, "Stride points")."""
    theta = omega * dt
    if abs(theta) < _SERIES_BELOW:  # Taylor series: no division by a tiny omega
        along, across = dt * (1.0 - theta**2 / 6.0), 0.5 * dt * theta * (1.0 - theta**2 / 12.0)
    else:  # sin(theta) / omega and (1 - cos(theta)) / omega, the latter without cancellation
        along, across = np.sin(theta) / omega, 2.0 * np.sin(0.5 * theta) ** 2 / omega
    return np.array([[along, -across], [across, along]]) @ np.asarray(v, dtype=float)


def support_motion(points: np.ndarray, v: np.ndarray, omega: float, dt: float) -> np.ndarray:
    """(n, 2) m, planted (world-fixed) body-frame `points` after the body moved for `dt` s at
    `v`, `omega`: p' = R(-omega dt) (p - displacement), solving dp/dt = -(v + omega x p)."""
    return (points - body_displacement(v, omega, dt)) @ rot2(omega * dt)


def planted_before(points: np.ndarray, v: np.ndarray, omega: float, dt: float) -> np.ndarray:
    """(n, 2) m, where planted body-frame `points` were `dt` s earlier, the body moving at
    `v`, `omega` meanwhile: the inverse of `support_motion`."""
    return points @ rot2(omega * dt).T + body_displacement(v, omega, dt)


def stride_points(
    neutral: np.ndarray, v: np.ndarray, omega: float, t_support: float
) -> tuple[np.ndarray, np.ndarray]:
    """(touchdown, lift-off), each (n, 2) m in the body frame, of a support phase of
    `t_support` s at `v`, `omega` that passes the `neutral` points at mid-support (eqs. 2-4,
    generalised to turning)."""
    half = 0.5 * t_support
    touchdown = planted_before(neutral, v, omega, half)
    lift_off = support_motion(neutral, v, omega, half)
    return touchdown, lift_off
