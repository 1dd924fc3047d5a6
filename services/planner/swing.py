"""Swing path (paper eq. 5): one sixth-order polynomial per axis in u = t / T_swing in [0, 1].

Conditions: q(0) = lift-off, q(1/2) = mid, q(1) = touchdown, q'(0) = q'(1) = 0 and (our
choice for the paper's open seventh) q''(0) = q''(1) = 0. Closed form, step up/down paths and
re-solving: README.md, "Swing path".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.polynomial import polynomial as P

Condition = tuple[float, int, np.ndarray]  # (u, derivative order, value per axis)
G = np.array([0.0, 0.0, 0.0, 10.0, -15.0, 6.0, 0.0])  # g(u), the minimum-jerk quintic
FLAT_M = 1e-6  # height differences below this (rounding) are a flat step: no vertical part
B = 64.0 * np.array([0.0, 0.0, 0.0, 1.0, -3.0, 3.0, -1.0])  # h(u) = 64 u^3 (1 - u)^3


def boundary_polynomial(conditions: Sequence[Condition]) -> np.ndarray:
    """(n, axes) coefficients, lowest order first, of the degree n-1 polynomial meeting the n
    `conditions` q^(k)(u) = value: one n x n solve (u in [0, 1] keeps it well conditioned)."""
    n = len(conditions)
    a = np.zeros((n, n))
    for row, (u, k, _) in enumerate(conditions):
        for j in range(k, n):
            a[row, j] = math.perm(j, k) * u ** (j - k)
    return np.linalg.solve(a, np.array([np.atleast_1d(v) for _, _, v in conditions], float))


def swing_coefficients(start: np.ndarray, mid: np.ndarray, end: np.ndarray) -> np.ndarray:
    """(7, axes) coefficients of eq. 5 through `start`, `mid` (u = 1/2) and `end` (m), with
    zero velocity and acceleration at both ends."""
    zero = np.zeros_like(np.atleast_1d(np.asarray(start, float)))
    return boundary_polynomial(
        [(0.0, 0, start), (0.5, 0, mid), (1.0, 0, end)]
        + [(u, k, zero) for u in (0.0, 1.0) for k in (1, 2)]
    )


def horner_columns(coeffs: np.ndarray) -> tuple[tuple[float, ...], ...]:
    """Per axis, the (n, axes) `coeffs` (lowest order first) as floats, highest order first:
    what `horner` takes."""
    return tuple(tuple(column) for column in coeffs[::-1].T.tolist())


def horner(u: float, columns: Sequence[Sequence[float]]) -> list[float]:
    """Each polynomial of `columns` (`horner_columns`) at `u`: Horner's rule on floats in the
    order of operations of numpy's `polyval`, so bit-identical to it, without its per-call
    array work (the planner evaluates a few paths per tick)."""
    values = []
    for column in columns:
        acc = column[0] + u * 0
        for c in column[1:]:
            acc = c + acc * u
        values.append(acc)
    return values


G_COLUMNS = horner_columns(G[:, None])


def smooth_step(u: float) -> float:
    """g(u) = 10u^3 - 15u^4 + 6u^5, the minimum-jerk quintic 0 -> 1 (eq. 5 through 0, 1/2, 1),
    with u clamped to [0, 1]."""
    return horner(min(max(u, 0.0), 1.0), G_COLUMNS)[0]


@dataclass(frozen=True)
class Segment:
    """One polynomial piece over the step progress [s0, s1], in u = (s - s0) / (s1 - s0);
    coefficients (n, 3) m: x, y in the body frame, z in the plan frame."""

    s0: float
    s1: float
    coeffs: np.ndarray  # (n, 3): x, y (body frame), z (planner world frame)
    columns: tuple[tuple[float, ...], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "columns", horner_columns(self.coeffs))

    def values(self, s: float, order: int = 0) -> list[float]:
        """Per axis, the position (m, order 0) or its order-th derivative with respect to s."""
        span = self.s1 - self.s0
        columns = horner_columns(P.polyder(self.coeffs, order)) if order else self.columns
        scale = span**order
        return [v / scale for v in horner((s - self.s0) / span, columns)]

    def at(self, s: float, order: int = 0) -> np.ndarray:
        """(3,) position (m, order 0) or its order-th derivative with respect to s."""
        return np.array(self.values(s, order))


@dataclass(frozen=True)
class SwingPath:
    """A swing as consecutive polynomial pieces over the step progress s in [0, 1], plus
    corrections that add to it from their own s0 on (`resolved`)."""

    segments: tuple[Segment, ...]
    apex_s: float  # where the path passes its mid point (the apex)
    corrections: tuple[Segment, ...] = ()

    def at(self, s: float, order: int = 0) -> np.ndarray:
        """(3,) position (m, order 0) or its order-th derivative at s (clamped to [0, 1])."""
        s = min(max(s, 0.0), 1.0)
        seg = next(g for g in reversed(self.segments) if g.s0 <= s)
        added = [0.0, 0.0, 0.0]
        for c in self.corrections:
            if c.s0 <= s:
                added = [a + v for a, v in zip(added, c.values(s, order), strict=True)]
        return np.array([v + a for v, a in zip(seg.values(s, order), added, strict=True)])

    def resolved(self, s_now: float, end_z: float, apex_z: float) -> SwingPath:
        """The rest of the swing from `s_now` re-solved for new `end_z` and `apex_z` (m): adds
        dz(u) = (end change) g(u) + (apex rise) h(u), u = (s - s_now) / (1 - s_now), with no
        jerk at s_now (README.md). x and y are kept; the apex is only ever raised."""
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
    over_z: float | None = None,
) -> SwingPath:
    """The swing (eq. 5) from `lift_off_xy` to `touchdown_xy` (body frame, m) with the heights
    of sec. 3.1.3 (`heights.StepHeights`, plan frame, m). Mid point: the ends' average in x, y
    (eq. 3's neutral point in steady walking), apex_z in z. The foot rises straight from
    lift_z to start_z, travels (eq. 5) to over_z above the touchdown (None: start_z) and
    drops straight onto end_z; a piece of no height is left out. So a step up rises first and
    a step down drops last, and it never cuts the edge it steps off; the pieces share the
    swing in proportion to their lengths (README.md, "Swing path")."""
    over_z = start_z if over_z is None else over_z
    lo = np.append(lift_off_xy, lift_z)
    start = np.append(lift_off_xy, start_z)
    above = np.append(touchdown_xy, over_z)
    end = np.append(touchdown_xy, end_z)
    mid = np.append(0.5 * (lift_off_xy + touchdown_xy), apex_z)
    rise, drop = start_z - lift_z > FLAT_M, over_z - end_z > FLAT_M
    up, down = (start_z - lift_z) * rise, (over_z - end_z) * drop  # m, vertical pieces
    travel = float(np.linalg.norm(touchdown_xy - lift_off_xy)) + (apex_z - start_z)
    travel += apex_z - over_z
    total = up + travel + down
    s0, s1 = (up / total, (up + travel) / total)
    a, b = (start if rise else lo), (above if drop else end)
    move = Segment(s0 if rise else 0.0, s1 if drop else 1.0, swing_coefficients(a, mid, b))
    pieces = [move]
    if rise:
        pieces.insert(0, Segment(0.0, s0, swing_coefficients(lo, 0.5 * (lo + start), start)))
    if drop:
        pieces.append(Segment(s1, 1.0, swing_coefficients(above, 0.5 * (above + end), end)))
    return SwingPath(tuple(pieces), 0.5 * (move.s0 + move.s1))
