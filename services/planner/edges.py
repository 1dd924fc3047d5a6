"""Footholds clear of edges (issue 13): a foothold within a foot radius and a margin of a
height jump among the measured terrain points around it moves onto the flat side before it
is requested. Pure: plain arrays in, a shift out. Rule: README.md, "Footholds clear of edges".

Each request carries a grid of probe points around the next step's footholds (`probe_points`,
answered with the swing path points); the planner remembers what was measured
(`clearance.TerrainMemory`) and, when it predicts those footholds a step later, looks for an
edge around each (`edge_shift`). The prediction itself (eqs. 6-10) is unchanged: the shift
moves the touchdown point the prediction is made of.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

PROBE_PITCH_M = 0.012  # m, spacing of the probe grid around a next step's foothold
PROBE_HALF = 2  # the grid runs this many pitches either side: 5 x 5 points, +-24 mm
EDGE_M = 0.004  # m, two measured points this far apart in height stand across an edge
#                 (boxes overlap in steps of a few mm; the depth noise on flat ground is ~1 mm)
SAFE_M = 0.028  # m, least distance from a foothold to a measured point across an edge: the
#                 foot sphere's 10 mm radius, its centre up to 4 mm behind the tip, half the
#                 probe pitch (the edge lies somewhere between two points) and some 8 mm of
#                 pose error and leg lag (the tibia leans over what is beside the foot)
TIBIA_SLOPE = 0.5  # m per m: a wall above the foot must stand this much farther per metre
#                    of its height (the tibia leans over it toward the hip, at lift-off
#                    some 27 deg from vertical: on `stairs` it met the riser's top edge)
MAX_SHIFT_M = 0.030  # m, the farthest a foothold moves (the probe grid's edge and NEAR_M)
SHIFT_PITCH_M = 0.004  # m, spacing of the candidate positions of a moved foothold
NEAR_M = 0.008  # m, a candidate stands on the height of the nearest measured point this near
LOOK_M = MAX_SHIFT_M + SAFE_M + TIBIA_SLOPE * 0.05  # m, the points that matter (50 mm walls)


def probe_points(centres: np.ndarray) -> np.ndarray:
    """(n * 25, 2) m: the probe grid (PROBE_PITCH_M, +-PROBE_HALF pitches) around each of the
    (n, 2) `centres` (m, world), centre by centre."""
    k = np.arange(-PROBE_HALF, PROBE_HALF + 1) * PROBE_PITCH_M
    grid = np.stack(np.meshgrid(k, k, indexing="ij"), axis=-1).reshape(-1, 2)
    return (np.asarray(centres)[:, None, :] + grid[None]).reshape(-1, 2)


def shift_candidates() -> np.ndarray:
    """(m, 2) m: the shifts tried, on a SHIFT_PITCH_M grid within MAX_SHIFT_M, nearest first
    (ties in a fixed order: the result does not depend on sort stability)."""
    n = int(MAX_SHIFT_M / SHIFT_PITCH_M)
    k = np.arange(-n, n + 1) * SHIFT_PITCH_M
    grid = np.stack(np.meshgrid(k, k, indexing="ij"), axis=-1).reshape(-1, 2)
    grid = grid[np.hypot(*grid.T) <= MAX_SHIFT_M + 1e-12]
    order = np.lexsort((grid[:, 1], grid[:, 0], np.round(np.hypot(*grid.T), 9)))
    return grid[order]


CANDIDATES = shift_candidates()


def edge_margin(at: np.ndarray, xy: np.ndarray, z: np.ndarray) -> tuple[float, float]:
    """(height, margin) at the (2,) point `at` (m): the height z (m) of the nearest of the
    measured points (`xy` (n, 2), `z` (n,) m) within NEAR_M (nan: none, margin -inf), and
    how much farther (m) than it needs every measured point across an edge (more than EDGE_M
    above or below it) stands: SAFE_M, plus TIBIA_SLOPE times its height above (inf: none;
    negative: too near)."""
    d = np.hypot(*(xy - at).T)
    if not len(d) or d.min() > NEAR_M:
        return float("nan"), -np.inf
    height = float(z[np.argmin(d)])
    across = np.abs(z - height) > EDGE_M
    need = SAFE_M + TIBIA_SLOPE * np.maximum(z - height, 0.0)
    return height, float((d - need)[across].min(initial=np.inf))


def edge_shift(
    foothold: np.ndarray,
    xy: np.ndarray,
    z: np.ndarray,
    fits: Callable[[np.ndarray], bool] = lambda shift: True,
) -> np.ndarray:
    """(2,) m, how far to move the (2,) `foothold` (m) off an edge: zero where it has no
    edge too near (`edge_margin` of the measured points `xy` (n, 2) m, heights `z` (n,) m,
    not negative) or no measured point near it (unknown ground is not this rule's); else the
    nearest candidate shift (`CANDIDATES`) that `fits` (the leg's reach) with no edge too
    near, else the one with the largest margin if that beats the foothold's own."""
    foothold = np.asarray(foothold, dtype=float)
    near = np.hypot(*(xy - foothold).T) <= LOOK_M
    xy, z = xy[near], z[near]
    height, margin = edge_margin(foothold, xy, z)
    if np.isnan(height) or margin >= 0.0:
        return np.zeros(2)
    best, best_margin = np.zeros(2), margin
    for shift in CANDIDATES[1:]:
        h, m = edge_margin(foothold + shift, xy, z)
        if np.isnan(h) or m <= best_margin or not fits(shift):
            continue
        if m >= 0.0:
            return shift.copy()
        best, best_margin = shift, m
    return best.copy()
