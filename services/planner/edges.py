"""Footholds clear of edges (issue 13): a foothold within a foot radius and a margin of a
height jump among the measured terrain points around it moves onto the flat side before it
is requested. Pure: plain arrays in, a shift out. Rule: README.md, "Footholds clear of edges".

Each request carries a grid of probe points around the next step's footholds (`probe_points`,
answered with the swing path points); the planner remembers what was measured
(`clearance.TerrainMemory`) and the jumps between neighbouring probes of one reply
(`EdgeMemory`: a slope rises less, the robot's own legs in view are `spikes`) and, when it
predicts those footholds a step later, looks for an edge around each (`edge_shift`). The
prediction itself (eqs. 6-10) is unchanged: the shift moves the touchdown point the
prediction is made of.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import pairwise

import numpy as np

PROBE_PITCH_M = 0.012  # m, spacing of the probe grid around a next step's foothold
PROBE_HALF = 2  # the grid runs this many pitches either side: 5 x 5 points, +-24 mm
PROBE_SIDE = 2 * PROBE_HALF + 1  # probes along a side of the grid
EDGE_M = 0.006  # m, two neighbouring probes of one reply (a pitch apart) this far apart in
#                 height stand across an edge: a slope under 26 deg rises less (on the hexagon's
#                 10 deg ramp they differ by up to 5.5 mm, 2.1 of it the slope, the rest two
#                 snapshots' depth and pose errors; the depth noise on flat ground is ~1 mm, a
#                 smaller step no hazard to a 10 mm foot). Of one reply only: another reply's
#                 view, from another pose, may be some 6 mm off
EDGE_PAIRS = 400  # jumps remembered (`EdgeMemory`): a reply of rubble has some 20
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
SPIKE_SIMILAR = 1  # a probe above all its measured neighbours but this many by more than EDGE_M
#                   is a thin thing (20 mm, under two pitches): a box (50 mm and more, any yaw)
#                   has two on it, but at a grid's side its corner may poke in by one or two
SPIKE_KNOWN = 5  # of its 8 neighbours at least this many measured (fewer say too little)
LEG_M = 0.030  # m, such a thin thing this near a foot of the robot is that foot or its tibia
#                in the camera's view (seen within 17 mm of a standing foot, 11-48 mm high)
FEET_REPLIES = 3  # the feet of this many replies are looked at: an older snapshot answers
#                   what the newest does not see (legs there seen where they stood a step ago)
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


def neighbours(z: np.ndarray) -> np.ndarray:
    """(8, g, k, k) the heights of the 8 neighbours of each point of the (g, k, k) grids `z`
    (nan beyond a grid's side)."""
    pad = np.pad(z, ((0, 0), (1, 1), (1, 1)), constant_values=np.nan)
    k = z.shape[1]
    return np.array(
        [
            pad[:, 1 + i : 1 + i + k, 1 + j : 1 + j + k]
            for i in (-1, 0, 1)
            for j in (-1, 0, 1)
            if i or j
        ]
    )


def spikes(xy: np.ndarray, z: np.ndarray, feet: np.ndarray) -> np.ndarray:
    """(g, k, k) bool, the points of the (g, k, k, 2) probe grids `xy` (m) of heights `z`
    (g, k, k) (m, nan = unknown) that are the robot's own foot or tibia seen by the camera,
    not terrain: more than EDGE_M above all but SPIKE_SIMILAR of their measured neighbours
    (at least SPIKE_KNOWN) and within LEG_M of one of the (n, 2) `feet` (m, world)."""
    around = neighbours(z)
    known = np.isfinite(around).sum(axis=0)
    thin = (known >= SPIKE_KNOWN) & (
        (around < z[None] - EDGE_M).sum(axis=0) >= known - SPIKE_SIMILAR
    )
    to_feet = np.hypot(*np.moveaxis(xy[..., None, :] - feet, -1, 0))  # (g, k, k, n) m
    return thin & (to_feet.min(axis=-1, initial=np.inf) <= LEG_M)


def line_jumps(xy: np.ndarray, z: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The edges along one line of probes (`xy` (k, 2) m a pitch apart, heights `z` (k,) m,
    nan = unknown): each two measured ones with only unknown ones between them, n pitches
    apart, more than n EDGE_M apart in height; as ((2, 2) m, (2,) m) points and heights, the
    lower first. Across a gap (the shadow behind a drop) the lower one is placed a pitch past
    the higher: the drop may begin anywhere past the last probe seen on top."""
    known = np.flatnonzero(np.isfinite(z))
    out = []
    for a, b in pairwise(known):
        if abs(z[b] - z[a]) <= EDGE_M * (b - a):
            continue
        hi, lo = (b, a) if z[b] > z[a] else (a, b)
        past = hi + np.sign(lo - hi)
        out.append((np.array([xy[past], xy[hi]]), np.array([z[lo], z[hi]])))
    return out


def grid_jumps(xy: np.ndarray, z: np.ndarray, feet: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The edges in the (g, k, k, 2) grids `xy` (m) of heights `z` (g, k, k) (m, nan =
    unknown): the `line_jumps` along every row and column, the `spikes` by the (n, 2) `feet`
    (m) left out; ((m, 2, 2) m, their points (lower first), (m, 2) m, heights)."""
    z = np.where(spikes(xy, z, feet), np.nan, z)
    lines = [(xy[g, i], z[g, i]) for g in range(len(z)) for i in range(z.shape[1])]
    lines += [(xy[g, :, j], z[g, :, j]) for g in range(len(z)) for j in range(z.shape[2])]
    jumps = [jump for line in lines for jump in line_jumps(*line)]
    if not jumps:
        return np.zeros((0, 2, 2)), np.zeros((0, 2))
    return np.array([p for p, _ in jumps]), np.array([h for _, h in jumps])


@dataclass
class EdgeMemory:
    """The last EDGE_PAIRS jumps measured (`grid_jumps`, world): ground measured again
    replaces what was remembered of it (a newer, nearer view; a leg since moved away)."""

    xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    z: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    feet: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # of FEET_REPLIES

    def add(self, xy: np.ndarray, z: np.ndarray, feet: np.ndarray) -> None:
        """Remember the jumps of the probe grids `xy` ((g * 25, 2) m, `probe_points` order)
        with heights `z` (m, nan = unknown), measured with the robot's feet at `feet` ((n, 2)
        m, world; legs are looked for by those of the last FEET_REPLIES), forgetting those
        with both ends measured again (a measured probe within NEAR_M of each)."""
        self.feet = np.vstack([self.feet, feet])
        self.feet = self.feet[max(0, len(self.feet) - FEET_REPLIES * len(feet)) :]
        xy = xy.reshape(-1, PROBE_SIDE, PROBE_SIDE, 2)
        z = z.reshape(-1, PROBE_SIDE, PROBE_SIDE)
        known = xy[np.isfinite(z)]
        if len(self.z) and len(known):
            d = np.hypot(*(self.xy[:, :, None] - known[None, None]).transpose(3, 0, 1, 2))
            again = (d.min(axis=2) <= NEAR_M).all(axis=1)
            self.xy, self.z = self.xy[~again], self.z[~again]
        pairs_xy, pairs_z = grid_jumps(xy, z, self.feet)
        self.xy = np.concatenate([self.xy, pairs_xy])[-EDGE_PAIRS:]
        self.z = np.concatenate([self.z, pairs_z])[-EDGE_PAIRS:]


def edge_margin(
    at: np.ndarray, xy: np.ndarray, z: np.ndarray, edges: EdgeMemory
) -> tuple[float, float]:
    """(height, margin) at the (2,) point `at` (m): the height z (m) of the nearest of the
    measured points (`xy` (n, 2), `z` (n,) m) within NEAR_M (nan: none, margin -inf), and
    how much farther (m) than it needs the point across each of the `edges` (of its pair, the
    one farther from that height) stands: SAFE_M, plus TIBIA_SLOPE times its rise over the
    other (inf: none; negative: too near)."""
    d = np.hypot(*(xy - at).T)
    if not len(d) or d.min() > NEAR_M:
        return float("nan"), -np.inf
    height = float(z[np.argmin(d)])
    far = np.argmax(np.abs(edges.z - height), axis=1)  # 0: the lower one is across
    across = edges.xy[np.arange(len(far)), far]
    rise = np.where(far == 1, 1.0, 0.0) * (edges.z[:, 1] - edges.z[:, 0])
    need = SAFE_M + TIBIA_SLOPE * rise
    return height, float((np.hypot(*(across - at).T) - need).min(initial=np.inf))


def edge_shift(
    foothold: np.ndarray,
    xy: np.ndarray,
    z: np.ndarray,
    edges: EdgeMemory,
    fits: Callable[[np.ndarray], bool] = lambda shift: True,
) -> np.ndarray:
    """(2,) m, how far to move the (2,) `foothold` (m) off an edge: zero where it has no
    edge too near (`edge_margin` of the measured points `xy` (n, 2) m, heights `z` (n,) m,
    and the `edges`, not negative) or no measured point near it (unknown ground is not this
    rule's); else the nearest candidate shift (`CANDIDATES`) that `fits` (the leg's reach)
    with no edge too near, else the one with the largest margin if that beats the foothold's
    own."""
    foothold = np.asarray(foothold, dtype=float)
    near = np.hypot(*(xy - foothold).T) <= LOOK_M
    xy, z = xy[near], z[near]
    close = (np.hypot(*(edges.xy - foothold).transpose(2, 0, 1)) <= LOOK_M).any(axis=1)
    edges = EdgeMemory(edges.xy[close], edges.z[close])
    height, margin = edge_margin(foothold, xy, z, edges)
    if np.isnan(height) or margin >= 0.0:
        return np.zeros(2)
    best, best_margin = np.zeros(2), margin
    for shift in CANDIDATES[1:]:
        h, m = edge_margin(foothold + shift, xy, z, edges)
        if np.isnan(h) or m <= best_margin or not fits(shift):
            continue
        if m >= 0.0:
            return shift.copy()
        best, best_margin = shift, m
    return best.copy()


def shadow_floor(
    point: np.ndarray, lift_z: float, xy: np.ndarray, z: np.ndarray, reach_m: float
) -> float:
    """The lower side (m) of a drop that an unmeasured foothold `point` (2,) m lies beyond, from
    the remembered terrain (`xy` (n, 2) m, `z` (n,) m, the frame of `lift_z`): the lowest point
    within `reach_m` (m) more than EDGE_M below the leg's support height `lift_z` (m), where no
    point at about lift_z (not that low) lies within SAFE_M of it. A drop's shadow hides the
    ground just past its edge while the upper side is seen up to the edge and the lower one past
    the shadow; a foothold that near the upper side may stand on the edge. nan: no such drop."""
    d = np.hypot(*(np.asarray(xy) - point).T)
    near = d < reach_m
    low = z < lift_z - EDGE_M
    if not (near & low).any() or (~low & (d < SAFE_M)).any():
        return np.nan
    return float(z[near & low].min())


def across(at: np.ndarray, xy: np.ndarray, edges: EdgeMemory) -> np.ndarray:
    """(n,) bool, the points `xy` (n, 2) m that stand across one of the remembered `edges` from
    the point `at` (2,) m: on the other side of the bisector of its two probes (the edge lies
    between them), the line from `at` to the point crossing that bisector within half the
    probes' spacing of their midpoint (a grid's rows and columns, a pitch apart, each stand
    for as much of the edge)."""
    lo, hi = edges.xy[:, 0], edges.xy[:, 1]  # (m, 2) m
    mid, span = 0.5 * (lo + hi), hi - lo
    length = np.hypot(*span.T)  # (m,) m
    u = span / length[:, None]
    s_at = np.sum((at - mid) * u, axis=1)  # (m,) m, signed distance to each bisector
    s_xy = np.einsum("nmk,mk->nm", xy[:, None] - mid[None], u)  # (n, m) m
    opposite = s_at * s_xy < 0.0
    t = s_at / np.where(opposite, s_at - s_xy, 1.0)  # where the line meets the bisector
    meet = at + t[..., None] * (xy[:, None] - at)  # (n, m, 2) m
    rel = meet - mid
    lateral = np.abs(rel[..., 0] * u[:, 1] - rel[..., 1] * u[:, 0])  # (n, m) m, along the edge
    return (opposite & (lateral <= 0.5 * length)).any(axis=1)


def fill_height(
    at: np.ndarray, xy: np.ndarray, z: np.ndarray, edges: EdgeMemory, radius_m: float
) -> float:
    """The height (m) an unmeasured foothold `at` (2,) m takes from the remembered terrain
    (`xy` (n, 2) m, `z` (n,) m): the highest point within `radius_m` (m) that is not `across`
    one of the remembered `edges` from it (a foothold just past a drop's edge is not planned on
    the platform behind it); nan where there is none (the blind rules then apply)."""
    near = np.flatnonzero(np.hypot(*(np.asarray(xy) - at).T) < radius_m)
    keep = near[~across(np.asarray(at, dtype=float), xy[near], edges)]
    return float(z[keep].max()) if len(keep) else float("nan")
