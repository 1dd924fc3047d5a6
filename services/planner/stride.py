"""Stride points (paper eqs. 2-4) and the support motion, in the body frame.

Our frame is x forward, y left, z up; the crab angle psi is counter-clockwise from +x, so the
body velocity is v = |v| (cos psi, sin psi). The paper takes alpha and psi clockwise, and its
minus signs (y = -R_d sin(alpha) - (S_s/2) sin(psi)) turn them into exactly this y-left frame;
with counter-clockwise angles, d = (cos psi, sin psi) and N the neutral foot
(shared.geometry.neutral_feet, the paper's R_d point, eq. 3) they read:

    touchdown  T = N + (S_s/2) d      (paper's "start", eq. 2: where the support phase starts)
    lift-off   L = N - (S_s/2) d      (paper's "end",   eq. 4: where the support phase ends)

Decision (PAPER_NOTES **open**): the support phase runs T -> N -> L, the swing L -> T.

      x ^        d (walking direction, psi from +x)
        |       /
        |  T   /        support: the planted foot slides T -> N -> L opposite the body,
        |   \\          so the body moves along +d;
        |    N          swing: the foot flies back L -> T over the apex (eq. 5).
        |     \\
        |      L
  y <---+

Turning: a planted foot is fixed in the world, so in the body frame it moves as
dp/dt = -(v + omega x p) (a rigid motion). `support_motion` integrates that exactly over a
tick (the body runs along a circular arc at constant v and omega), and `stride_points` picks
the touchdown so that the foot passes its neutral point N at mid-support; with omega = 0 they
reduce to eqs. 2-4 above.
"""

from __future__ import annotations

import numpy as np

from services.planner.plane import rot2

_SERIES_BELOW = 1e-4  # turn per interval (rad) below which the series is exact to 1e-18


def body_displacement(v: np.ndarray, omega: float, dt: float) -> np.ndarray:
    """(2,) displacement of the body over `dt` at constant body-frame velocity `v` and yaw rate
    `omega`, expressed in the body frame at the start: integral_0^dt R(omega t) v dt."""
    theta = omega * dt
    if abs(theta) < _SERIES_BELOW:  # Taylor series: no division by a tiny omega
        along, across = dt * (1.0 - theta**2 / 6.0), 0.5 * dt * theta * (1.0 - theta**2 / 12.0)
    else:  # sin(theta) / omega and (1 - cos(theta)) / omega, the latter without cancellation
        along, across = np.sin(theta) / omega, 2.0 * np.sin(0.5 * theta) ** 2 / omega
    return np.array([[along, -across], [across, along]]) @ np.asarray(v, dtype=float)


def support_motion(points: np.ndarray, v: np.ndarray, omega: float, dt: float) -> np.ndarray:
    """(n, 2) world-fixed (planted) points in the body frame after the body moved for `dt`:
    p' = R(-omega dt) (p - displacement), the exact solution of dp/dt = -(v + omega x p)."""
    return (points - body_displacement(v, omega, dt)) @ rot2(omega * dt)


def stride_points(
    neutral: np.ndarray, v: np.ndarray, omega: float, t_support: float
) -> tuple[np.ndarray, np.ndarray]:
    """(touchdown, lift-off) (n, 2) of a support phase of `t_support` s that passes the neutral
    points at mid-support (eqs. 2-4 generalised to turning; see the module docstring)."""
    half = 0.5 * t_support
    d = body_displacement(v, omega, half)
    touchdown = neutral @ rot2(omega * half).T + d  # the inverse of support_motion over half
    lift_off = support_motion(neutral, v, omega, half)
    return touchdown, lift_off
