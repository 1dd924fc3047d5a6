"""Swing clearance along the whole path (paper sec. 3.1.1, "any number of intermediate
points"): the travel piece of a swing (eq. 5) raised where the measured terrain stands under
it. Pure: plain arrays in, heights out. Rule and diagram: README.md, "Swing clearance".

The travel piece runs from start_z over the lift-off point to over_z over the touchdown
through the apex; in its own time u in [0, 1] (`swing.plan_swing`, README "Swing path")

    x, y(u) = L + (T - L) g(u)
    z(u)    = start_z (1 - g - h/2) + over_z (g - h/2) + apex_z h

so a point a fraction `f` of the way from L to T is passed at u = g^-1(f), and z there is
linear in the three heights: raising one of them by d raises z by d times its weight.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from services.planner.heights import StepHeights
from services.planner.swing import B, G

PATH_POINTS = 15  # points checked per swing, evenly spaced between lift-off and touchdown
SIDE_M = 0.015  # m, the points zigzag this far left and right of the line: the foot sphere
#                 (10 mm) swings beside it, as the body sways, by as much again
NEIGHBOURS = 2  # a point stands for the highest terrain this many points either side of it
#                 (so each stands for all three lanes of the zigzag)
CLEARANCE_M = 0.015  # m, foot tip over the terrain under it (the foot sphere's radius and a margin)
OBSTACLE_M = 0.005  # m, terrain this far above the higher end of a swing stands in its way
#                     (below it: depth noise on ground the plain swing clears anyway)
MAX_RAISES = 4 * PATH_POINTS  # raises of one height per swing (each clears its worst point)
SOLVE_TOL_M = 1e-9  # m, rounding of the linear raise
MEMORY_POINTS = 1600  # terrain points remembered (`TerrainMemory`): some 13 steps of replies
MEMORY_RADIUS_M = 0.012  # m, a remembered point this near stands for an unknown one


def path_fractions(n: int = PATH_POINTS) -> np.ndarray:
    """(n,) fractions of the way from lift-off to touchdown of the checked points: k / (n + 1)."""
    return np.arange(1, n + 1) / (n + 1)


def path_points(lift_off: np.ndarray, touchdown: np.ndarray) -> np.ndarray:
    """(PATH_POINTS, 2) points (m) along a swing from `lift_off` to `touchdown` (2-D, m, any
    frame) at `path_fractions`, zigzagging SIDE_M to the right, on and to the left of the
    line in turn."""
    d = touchdown - lift_off
    side = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-9)
    lanes = SIDE_M * (np.arange(PATH_POINTS) % 3 - 1.0)
    return lift_off + path_fractions()[:, None] * d + lanes[:, None] * side


def travel_u(fractions: np.ndarray) -> np.ndarray:
    """u in [0, 1] at which the travel piece is `fractions` of the way: g(u) = f (g strictly
    increasing inside; bisection to below 1e-15)."""
    lo, hi = np.zeros_like(fractions), np.ones_like(fractions)
    for _ in range(52):
        mid = 0.5 * (lo + hi)
        below = np.polynomial.polynomial.polyval(mid, G) < fractions
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def travel_weights(u: np.ndarray) -> np.ndarray:
    """(n, 3) weights of (start_z, over_z, apex_z) in the travel piece's z(u) (module doc)."""
    g = np.polynomial.polynomial.polyval(u, G)
    h = np.polynomial.polynomial.polyval(u, B)
    return np.column_stack([1.0 - g - 0.5 * h, g - 0.5 * h, h])


def clearance_needs(h: StepHeights, terrain: np.ndarray) -> np.ndarray:
    """(n,) m, the least foot height over each checked point (-inf: no obstacle there), from
    the plan-frame `terrain` (m, nan = unknown) at the points of `path_points`, in order.
    A point's terrain is the highest of it and its NEIGHBOURS either side (beyond the ends:
    lift_z, end_z), so an edge between points or under the foot sphere counts; it is an
    obstacle where that
    stands more than OBSTACLE_M above the higher end, and needs CLEARANCE_M over it. Unknown
    points (shadows, out of view) need nothing: what casts a shadow is itself in view."""
    n, k = len(terrain), NEIGHBOURS
    z = np.nan_to_num(np.concatenate([[h.lift_z] * k, terrain, [h.end_z] * k]), nan=-np.inf)
    around = np.max([z[i : i + n] for i in range(2 * k + 1)], axis=0)
    return np.where(around > max(h.lift_z, h.end_z) + OBSTACLE_M, around + CLEARANCE_M, -np.inf)


def clear_swing(h: StepHeights, terrain: np.ndarray) -> StepHeights:
    """The swing heights `h` with start_z, over_z and apex_z raised until the travel piece
    passes over every point's need (`clearance_needs` of the plan-frame `terrain`, m, nan =
    unknown, at `path_fractions`); each raise lifts the worst point's most effective height
    (the apex mid-swing, start_z or over_z near the ends) by just enough, the apex is kept at
    least as high as both ends; `short` counts the points still not cleared. The result's
    end heights (lift_z, end_z) are those of `h`: eq. 5's boundary conditions stay."""
    need = clearance_needs(h, terrain)
    if not np.isfinite(need).any():
        return h
    w = travel_weights(travel_u(path_fractions(len(terrain))))
    z = np.array([h.start_z, h.over_z, h.apex_z])
    for _ in range(MAX_RAISES):
        deficit = need - w @ z
        worst = int(np.argmax(deficit))
        if deficit[worst] <= SOLVE_TOL_M:
            break
        which = int(np.argmax(w[worst]))
        z[which] += deficit[worst] / w[worst, which] + SOLVE_TOL_M
        z[2] = max(z)
    raised = replace(h, start_z=float(z[0]), over_z=float(z[1]), apex_z=float(z[2]))
    return replace(raised, short=uncleared(raised, terrain))


def uncleared(h: StepHeights, terrain: np.ndarray) -> int:
    """How many of the points (`clear_swing`'s `terrain`) the travel piece of `h` passes
    under their need."""
    w = travel_weights(travel_u(path_fractions(len(terrain))))
    z = w @ np.array([h.start_z, h.over_z, h.apex_z])
    return int(np.sum(clearance_needs(h, terrain) - z > SOLVE_TOL_M))


def raised_by(base: StepHeights, raised: StepHeights, t: float) -> StepHeights:
    """The heights a share `t` in [0, 1] of the way from `base` to `raised` (start_z, over_z,
    apex_z; the ends are the same), for a raise cut back to the leg's reach."""
    return replace(
        raised,
        start_z=base.start_z + t * (raised.start_z - base.start_z),
        over_z=base.over_z + t * (raised.over_z - base.over_z),
        apex_z=base.apex_z + t * (raised.apex_z - base.apex_z),
    )


@dataclass
class TerrainMemory:
    """The last MEMORY_POINTS measured terrain points (world x, y, z m): a rear leg's path
    starts where the camera looked more than six snapshots ago (out of the height service's
    ring), but the legs ahead of it walked over that ground and had it measured."""

    xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    z: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def add(self, xy: np.ndarray, z: np.ndarray) -> None:
        """Remember the (n, 2) points `xy` with heights `z` (m; nan = unknown, not kept)."""
        known = np.isfinite(z)
        self.xy = np.vstack([self.xy, xy[known]])[-MEMORY_POINTS:]
        self.z = np.concatenate([self.z, z[known]])[-MEMORY_POINTS:]

    def filled(self, xy: np.ndarray, z: np.ndarray) -> np.ndarray:
        """`z` (m) at the (n, 2) points `xy` with each unknown (nan) replaced by the highest
        remembered point within MEMORY_RADIUS_M (still nan where there is none)."""
        unknown = np.flatnonzero(~np.isfinite(z))
        if not len(unknown) or not len(self.z):
            return z
        near = np.hypot(*(xy[unknown, None] - self.xy[None]).transpose(2, 0, 1)) < MEMORY_RADIUS_M
        out = z.copy()
        out[unknown] = np.where(
            near.any(axis=1), np.max(np.where(near, self.z, -np.inf), axis=1), np.nan
        )
        return out
