"""Swing path (paper eq. 5): one sixth-order polynomial per axis, in normalised time.

    q(u) = a0 + a1 u + ... + a6 u^6,   u = t / T_swing in [0, 1]

Seven conditions fix the seven coefficients (decision on the paper's open point: the paper
lists six, q(0), q(1/2), q(1), q'(0) = q'(1) = 0 and q''(1/2) = 0; we replace q''(1/2) = 0 by
zero acceleration at lift-off and touchdown, so the foot leaves and meets the ground without
a jerk in the servo command):

    q(0) = lift-off   q(1/2) = mid   q(1) = touchdown
    q'(0) = q'(1) = 0                q''(0) = q''(1) = 0

In closed form q = a + (b - a) g(u) + (m - (a + b)/2) h(u), with the minimum-jerk quintic
g = 10u^3 - 15u^4 + 6u^5 and the bump h = 64 u^3 (1 - u)^3; so q''(1/2) = 0 still holds when
the mid point is the average of the ends (x and y, see `plan_swing`), not for z.

      z ^           apex (mid, u = 1/2)
        |          .-*-.
        |        .'     '.
        |       /         \\          x, y: a = L, b = T, mid = (L + T)/2: a straight
        |      |           |               line in the body frame (one shape g for both)
        |  L __/           \\__ T    z:    a = lift-off height, b = touchdown height
        +--------------------------> u

The path is evaluated against the step progress s (not wall time), so the step frequency may
change during a swing: dq/dt = q'(s) ds/dt still vanishes wherever q'(s) and q''(s) do.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import polynomial as P

Condition = tuple[float, int, np.ndarray]  # (u, derivative order, value per axis)
G = np.array([0.0, 0.0, 0.0, 10.0, -15.0, 6.0, 0.0])  # g(u), the minimum-jerk quintic
FLAT_M = 1e-6  # height differences below this (rounding) are a flat step: no vertical part
B = 64.0 * np.array([0.0, 0.0, 0.0, 1.0, -3.0, 3.0, -1.0])  # h(u) = 64 u^3 (1 - u)^3


def boundary_polynomial(conditions: Sequence[Condition]) -> np.ndarray:
    """Coefficients (n, axes), lowest order first, of the degree n-1 polynomial meeting n
    conditions q^(k)(u) = value: one n x n solve (u within [0, 1] keeps it well conditioned)."""
    n = len(conditions)
    a = np.zeros((n, n))
    for row, (u, k, _) in enumerate(conditions):
        for j in range(k, n):
            a[row, j] = math.perm(j, k) * u ** (j - k)
    return np.linalg.solve(a, np.array([np.atleast_1d(v) for _, _, v in conditions], float))


def swing_coefficients(start: np.ndarray, mid: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(7, axes) coefficients of eq. 5 with our seven conditions (module docstring)."""
    zero = np.zeros_like(np.atleast_1d(np.asarray(start, float)))
    return boundary_polynomial(
        [(0.0, 0, start), (0.5, 0, mid), (1.0, 0, end)]
        + [(u, k, zero) for u in (0.0, 1.0) for k in (1, 2)]
    )


def smooth_step(u: float) -> float:
    """g(u), the minimum-jerk quintic 0 -> 1 (what eq. 5 gives for start 0, mid 1/2, end 1)."""
    return float(P.polyval(min(max(u, 0.0), 1.0), G))


@dataclass(frozen=True)
class Segment:
    """One polynomial piece over the step progress [s0, s1], in u = (s - s0) / (s1 - s0)."""

    s0: float
    s1: float
    coeffs: np.ndarray  # (n, 3): x, y (body frame), z (planner world frame)

    def at(self, s: float, order: int = 0) -> np.ndarray:
        """(3,) position (order 0) or its order-th derivative with respect to s."""
        span = self.s1 - self.s0
        c = P.polyder(self.coeffs, order) if order else self.coeffs
        return P.polyval((s - self.s0) / span, c) / span**order


@dataclass(frozen=True)
class SwingPath:
    """A swing as consecutive polynomial pieces over s in [0, 1], plus corrections that add
    to it from their own s0 on (that is how `resolved` changes the rest of a swing)."""

    segments: tuple[Segment, ...]
    apex_s: float  # where the path passes its mid point (the apex)
    corrections: tuple[Segment, ...] = ()

    def at(self, s: float, order: int = 0) -> np.ndarray:
        s = min(max(s, 0.0), 1.0)
        seg = next(g for g in reversed(self.segments) if g.s0 <= s)
        return seg.at(s, order) + sum(
            (c.at(s, order) for c in self.corrections if c.s0 <= s), np.zeros(3)
        )

    def resolved(self, s_now: float, end_z: float, apex_z: float) -> SwingPath:
        """The rest of the swing from `s_now` re-solved for new end and apex heights, by
        adding dz(u) = (end change) g(u) + (apex rise) h(u) over u = (s - s_now)/(1 - s_now):

            z ^        new   .-.          g and h start with zero value, velocity and
              |           .'    '.         acceleration: no jerk at s_now; g ends at 1
              |  old  .-'--.      '.       and h at 0, both with zero slope: the new
              |   ..-'      '-.     '.     end is met as a touchdown should be.
              +---|--------------'----*--> s
                s_now                 new end

        x and y stay as they are; the apex is only ever raised (a drop needs no more
        clearance); the result stays between the old path and the new ends, never wild."""
        end_change = end_z - self.at(1.0)[2]
        apex_rise = max(0.0, apex_z - self.at(self.apex_s)[2])
        dz = np.zeros((7, 3))
        dz[:, 2] = end_change * G + apex_rise * B
        correction = Segment(s_now, 1.0, dz)
        return SwingPath(self.segments, self.apex_s, (*self.corrections, correction))


def plan_swing(
    lift_off_xy: np.ndarray,
    touchdown_xy: np.ndarray,
    *,
    lift_z: float,
    start_z: float,
    apex_z: float,
    end_z: float,
) -> SwingPath:
    """The swing from the lift-off point to the touchdown point with the heights of sec. 3.1.3
    (`heights.StepHeights`), in the ground frame of the step (see `planner`).

    Mid point: the average of the ends in x and y (equal to the neutral point, eq. 3, in steady
    straight walking, and never a detour when a step starts elsewhere, e.g. from standing), and
    the apex height in z. Stepping up (start_z above the ground the foot stands on): the foot
    first rises straight up to start_z, then travels. Stepping down (end_z below start_z): the
    mirror image, the paper's "start height kept until the step ends" applied to the foot: it
    travels at the start height and only then goes straight down onto the lower foothold, so it
    never cuts the edge it steps off. The swing time is shared in proportion to the distances,
    so the foot keeps about the same pace.

         z ^     .-*-.                         .-*-.
           |   .'     '.                     .'     '.
    start_z|  +         '-- T       start_z --'         +   (straight down)
           |  | rise                                    |
    lift_z |  L                           end_z       T +
           +--------------------->  x   +------------------>  x
    """
    lo = np.append(lift_off_xy, lift_z)
    start = np.append(lift_off_xy, start_z)
    end = np.append(touchdown_xy, end_z)
    mid = np.append(0.5 * (lift_off_xy + touchdown_xy), apex_z)
    rise, drop = start_z - lift_z, start_z - end_z
    travel = float(np.linalg.norm(touchdown_xy - lift_off_xy)) + 2.0 * (apex_z - start_z)
    if rise > FLAT_M:
        f = rise / (rise + travel)
        lift = Segment(0.0, f, swing_coefficients(lo, 0.5 * (lo + start), start))
        move = Segment(f, 1.0, swing_coefficients(start, mid, end))
        return SwingPath((lift, move), 0.5 * (1.0 + f))
    if drop > FLAT_M:
        above = np.append(touchdown_xy, start_z)
        f = travel / (travel + drop)
        move = Segment(0.0, f, swing_coefficients(lo, mid, above))
        down = Segment(f, 1.0, swing_coefficients(above, 0.5 * (above + end), end))
        return SwingPath((move, down), 0.5 * f)
    return SwingPath((Segment(0.0, 1.0, swing_coefficients(lo, mid, end)),), 0.5)
