"""Footholds clear of edges (issue 13): the edge rule on plain data. A foothold near a height
jump among the measured points moves onto the flat side, by the least shift that clears it;
flat, sloping or unknown ground and the robot's own legs in view move nothing; a box is not
a leg; the reach predicate is obeyed; the plumbing (the next step's footholds, a world shift
in the body frame) is exact."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from services.planner.clearance import MEMORY_RADIUS_M, TerrainMemory
from services.planner.edges import (
    CANDIDATES,
    EDGE_M,
    EDGE_PAIRS,
    FEET_REPLIES,
    MAX_SHIFT_M,
    PROBE_HALF,
    PROBE_PITCH_M,
    SAFE_M,
    TIBIA_SLOPE,
    EdgeMemory,
    across,
    edge_margin,
    edge_shift,
    fill_height,
    grid_jumps,
    line_jumps,
    probe_points,
    shadow_floor,
    spikes,
)
from services.planner.footholds import predict_footholds, world_yaw
from services.planner.plane import rot2
from services.planner.stride import planted_before, support_motion

PITCH = 0.004  # m, the measured points' grid (finer than the probes: the rule, not sampling)
NO_FEET = np.zeros((0, 2))  # m, no foot of the robot near what is measured


def measured(centre: np.ndarray, height) -> tuple[np.ndarray, np.ndarray, EdgeMemory]:
    """A grid of measured points +-60 mm around `centre` with heights `height(xy)`, and its
    jumps."""
    k = np.arange(-15, 16) * PITCH
    xy = np.stack(np.meshgrid(k, k, indexing="ij"), axis=-1).reshape(-1, 2) + centre
    z = np.array([height(p) for p in xy])
    return xy, z, EdgeMemory(*grid_jumps(xy.reshape(1, 31, 31, 2), z.reshape(1, 31, 31), NO_FEET))


def probed(centres: np.ndarray, height) -> tuple[np.ndarray, np.ndarray, EdgeMemory]:
    """The probe grids around `centres` (m) measured as one reply of heights `height(xy)`."""
    xy = probe_points(centres)
    z = np.array([height(p) for p in xy])
    edges = EdgeMemory()
    edges.add(xy, z, NO_FEET)
    return xy, z, edges


def wall_at(x_edge: float, low: float, high: float):
    """Terrain `high` (m) beyond x = x_edge (m), `low` before it: a box's side across +x."""
    return lambda p: high if p[0] >= x_edge else low


def test_probe_grid_is_centred_and_spaced() -> None:
    centres = np.array([[1.0, 2.0], [-0.5, 0.25]])
    pts = probe_points(centres).reshape(2, -1, 2)
    n = (2 * PROBE_HALF + 1) ** 2
    assert pts.shape == (2, n, 2)
    np.testing.assert_allclose(pts.mean(axis=1), centres, atol=1e-12)
    span = PROBE_HALF * PROBE_PITCH_M
    np.testing.assert_allclose(np.abs(pts - centres[:, None]).max(axis=(0, 1)), [span, span])


def test_candidates_nearest_first_within_reach_of_the_shift() -> None:
    d = np.hypot(*CANDIDATES.T)
    assert d[0] == 0.0 and np.all(np.diff(d) >= -1e-12) and d.max() <= MAX_SHIFT_M + 1e-12


def test_flat_ground_moves_nothing() -> None:
    f = np.array([0.3, -0.1])
    xy, z, e = measured(f, lambda p: 0.02)
    assert np.all(edge_shift(f, xy, z, e) == 0.0)


def test_unknown_foothold_moves_nothing() -> None:
    f = np.array([0.3, -0.1])
    xy, z, e = measured(
        f + np.array([0.2, 0.0]), wall_at(0.5, 0.0, 0.04)
    )  # nothing measured near f
    assert np.all(edge_shift(f, xy, z, e) == 0.0)


@settings(max_examples=60, deadline=None)
@given(
    gap=st.floats(-0.02, 0.02),  # m, foothold to the wall along x (negative: on the box)
    high=st.floats(2 * EDGE_M, 0.05),  # m, the box's height over the floor
)
def test_a_foothold_by_a_wall_moves_clear_of_it_along_x(gap: float, high: float) -> None:
    f = np.array([0.4, 0.1])
    xy, z, e = measured(f, wall_at(f[0] + gap, 0.0, high))
    shift = edge_shift(f, xy, z, e)
    moved = f + shift
    h, margin = edge_margin(moved, xy, z, e)
    assert abs(shift[1]) < 1e-12  # straight away from a straight wall
    assert h == (high if moved[0] >= f[0] + gap else 0.0)
    # clear where a clear point is in range: on the box SAFE_M past the edge, on the floor
    # SAFE_M and the tibia's lean short of it
    on_box = max(0.0, gap + SAFE_M + PITCH)
    on_floor = max(0.0, SAFE_M + TIBIA_SLOPE * high - gap + PITCH)
    if min(on_box, on_floor) <= MAX_SHIFT_M - PITCH:
        assert margin >= 0.0, (gap, high, shift)
        assert np.hypot(*shift) <= min(on_box, on_floor) + 1e-9
    else:  # none in range: the best it can
        assert margin > edge_margin(f, xy, z, e)[1]


def test_a_corner_moves_diagonally_off_both_walls() -> None:
    f = np.array([0.0, 0.0])
    box = lambda p: 0.01 if p[0] >= 0.005 and p[1] >= 0.005 else 0.0  # noqa: E731
    xy, z, e = measured(f, box)
    shift = edge_shift(f, xy, z, e)
    assert edge_margin(f + shift, xy, z, e)[1] >= 0.0
    assert shift[0] < 0.0 and shift[1] < 0.0  # onto the floor, away from the box


AROUND = np.array([[0.0, 0.0], [0.03, 0.0], [-0.03, 0.0], [0.0, 0.03], [0.0, -0.03]])  # m


@settings(max_examples=60, deadline=None)
@given(
    angle=st.floats(0.0, 15.0),  # deg, the slope
    heading=st.floats(-np.pi, np.pi),  # rad, the way it rises
    base=st.floats(-0.2, 0.2),  # m, its height at the foothold
    at=st.tuples(st.floats(-0.01, 0.01), st.floats(-0.01, 0.01)),  # m, the foothold
)
def test_a_slope_is_no_edge(angle: float, heading: float, base: float, at) -> None:
    """A ramp or side slope (up to 15 deg, any heading) moves no foothold: neighbouring
    probes a pitch apart rise less than EDGE_M, however far the farther ones stand."""
    rise = np.tan(np.radians(angle)) * np.array([np.cos(heading), np.sin(heading)])
    xy, z, e = probed(AROUND, lambda p: base + p @ rise)
    assert len(e.z) == 0
    assert np.all(edge_shift(np.array(at), xy, z, e) == 0.0)


def test_replies_from_two_views_a_few_mm_apart_make_no_edge() -> None:
    """Two replies of the same flat ground 6 mm apart in height (views from two poses): the
    jumps are between probes of one reply only."""
    edges = EdgeMemory()
    for offset, dz in ((0.0, 0.0), (0.006, 0.006)):
        edges.add(probe_points(AROUND + offset), np.full(len(AROUND) * 25, dz), NO_FEET)
    assert len(edges.z) == 0


@settings(max_examples=40, deadline=None)
@given(step=st.floats(0.008, 0.02), gap=st.floats(0.001, 0.015))
def test_a_step_of_10_mm_is_an_edge(step: float, gap: float) -> None:
    """A step (8 mm and more, here at the probes' own pitch) `gap` (m) before the foothold:
    the foothold on the floor moves back, clear of the step's top."""
    f = np.array([0.0, 0.0])
    xy, z, e = probed(AROUND, wall_at(gap, 0.0, step))
    assert len(e.z) and np.all(e.z[:, 1] - e.z[:, 0] == step)
    shift = edge_shift(f, xy, z, e)
    assert shift[0] < 0.0  # back (sideways by a little where the probes' pairs lie so)
    assert edge_margin(f + shift, xy, z, e)[1] >= 0.0


@settings(max_examples=40, deadline=None)
@given(drop=st.floats(0.02, 0.06), shadow=st.integers(1, 2))
def test_a_drop_into_a_shadow_is_an_edge_from_the_last_probe_on_top(
    drop: float, shadow: int
) -> None:
    """A step down (`drop` m) whose floor is hidden for `shadow` probes past the edge: the
    jump spans the gap, its lower end a pitch past the last probe seen on top, so a foothold
    on top by the edge moves back from it, not from the far floor."""
    row = np.arange(5) * PROBE_PITCH_M
    xy = np.column_stack([row, np.zeros(5)])
    z = np.where(row < 0.015, drop, 0.0)  # on top: the first two probes
    z[2 : 2 + shadow] = np.nan
    (jump,) = line_jumps(xy, z)
    np.testing.assert_allclose(jump[0], [xy[2], xy[1]])
    np.testing.assert_allclose(jump[1], [0.0, drop])
    flat = np.where(np.isnan(z), np.nan, 0.0)  # the same gap on flat ground: no edge
    assert line_jumps(xy, flat) == []


@settings(max_examples=60, deadline=None)
@given(
    at=st.tuples(st.integers(0, 4), st.integers(0, 4)),  # the probe on the leg
    wide=st.booleans(),  # the leg covers two neighbouring probes
    high=st.floats(2 * EDGE_M, 0.1),  # m, its height over the ground
    foot=st.tuples(st.floats(-0.012, 0.012), st.floats(-0.012, 0.012)),  # m, the foot from it
)
def test_a_leg_in_view_is_not_terrain(at, wide: bool, high: float, foot) -> None:
    """The robot's own foot or tibia seen by the camera: one probe (or two neighbours) far
    above the ground all around it, by one of the robot's feet, is no terrain: it makes no
    edge and moves nothing. The same thing with no foot near is terrain (a box's corner
    poking into the grid's side): an edge."""
    on = {at, (at[0], min(at[1] + 1, 4)) if wide else at}
    z = np.zeros((5, 5))
    for p in on:
        z[p] = high
    xy = probe_points(np.zeros((1, 2)))
    leg = xy.reshape(5, 5, 2)[at]
    seen = EdgeMemory()
    seen.add(xy, z.ravel(), (leg + np.array(foot))[None])
    corner = EdgeMemory()
    corner.add(xy, z.ravel(), leg[None] + 0.1)
    assert len(corner.z) > 0
    if all(i % 4 or j % 4 for i, j in on):  # at a grid's corner too few neighbours are known
        assert len(seen.z) == 0
        assert np.all(edge_shift(np.zeros(2), xy, z.ravel(), seen) == 0.0)


def test_a_leg_is_looked_for_where_the_feet_stood_in_the_last_replies() -> None:
    """An older snapshot answers what the newest does not see: a leg seen where a foot stood
    FEET_REPLIES - 1 replies ago is no terrain; one where none stood for longer is."""
    xy = probe_points(np.zeros((1, 2)))
    z = np.zeros(25)
    z[12] = 0.03
    far = np.array([[1.0, 1.0]])
    for replies_ago, is_leg in ((FEET_REPLIES - 1, True), (FEET_REPLIES, False)):
        edges = EdgeMemory()
        edges.add(xy + 1.0, np.zeros(25), np.zeros((1, 2)))  # the foot by the probe
        for _ in range(replies_ago - 1):
            edges.add(xy + 1.0, np.zeros(25), far)
        edges.add(xy, z, far)
        assert (len(edges.z) == 0) == is_leg


@settings(max_examples=80, deadline=None)
@given(
    sides=st.tuples(st.floats(0.05, 0.12), st.floats(0.05, 0.12)),  # m, rubble's boxes
    yaw=st.floats(0.0, np.pi),
    centre=st.tuples(st.floats(-0.06, 0.06), st.floats(-0.06, 0.06)),  # m, box to the grid
    high=st.floats(0.01, 0.04),  # m
)
def test_a_box_is_not_a_leg(sides, yaw: float, centre, high: float) -> None:
    """No point of a box (rubble's sizes, any yaw, anywhere under a 9 x 9 probe grid) with
    all its neighbours measured is taken for a leg, even with a foot beside it: at its
    sharpest corner two of them stand on it too. (At a grid's side a box's corner may poke in
    by one probe: only a foot of the robot near tells a leg from it.)"""
    k = np.arange(-4, 5) * PROBE_PITCH_M
    xy = np.stack(np.meshgrid(k, k, indexing="ij"), axis=-1)
    local = (xy - np.array(centre)) @ rot2(yaw)
    on_box = np.all(np.abs(local) <= np.array(sides) / 2, axis=-1)
    z = np.where(on_box, high, 0.0)
    feet = xy.reshape(-1, 2)  # a foot by every probe
    assert not np.any(spikes(xy[None], z[None], feet)[0, 1:-1, 1:-1])


def test_ground_measured_again_replaces_its_jumps() -> None:
    """A jump (a leg since moved away, an older view) is forgotten once both its probes are
    measured again; the memory keeps EDGE_PAIRS."""
    xy = probe_points(np.zeros((1, 2)))
    edges = EdgeMemory()
    edges.add(xy, np.where(xy[:, 0] > 0.005, 0.02, 0.0), NO_FEET)
    assert len(edges.z) == 5
    edges.add(xy + 0.003, np.zeros(25), NO_FEET)  # within NEAR_M of each
    assert len(edges.z) == 0
    for i in range(EDGE_PAIRS // 5 + 3):
        edges.add(xy + np.array([0.1 * i, 0.0]), np.where(xy[:, 0] > 0.005, 0.02, 0.0), NO_FEET)
    assert len(edges.z) == EDGE_PAIRS


def test_a_shift_the_reach_refuses_is_not_taken() -> None:
    f = np.array([0.4, 0.1])
    xy, z, e = measured(f, wall_at(f[0] + 0.008, 0.0, 0.01))  # a 10 mm box's side 8 mm ahead
    free = edge_shift(f, xy, z, e)
    assert free[0] < 0.0 and edge_margin(f + free, xy, z, e)[1] >= 0.0  # back, clear
    ahead = edge_shift(f, xy, z, e, fits=lambda s: s[0] >= 0.0)
    fitting = [c for c in CANDIDATES if c[0] >= 0.0]
    best = max(edge_margin(f + c, xy, z, e)[1] for c in fitting)
    assert ahead[0] >= 0.0 and edge_margin(f + ahead, xy, z, e)[1] == best
    assert np.all(edge_shift(f, xy, z, e, fits=lambda s: False) == 0.0)


def test_a_narrow_gap_takes_the_best_it_can() -> None:
    """Between two 20 mm wide boxes 30 mm apart no point is clear: the move goes to the
    candidate with the largest margin."""
    f = np.array([0.0, 0.0])
    boxes = lambda p: 0.04 if -0.027 <= p[0] < -0.007 or 0.023 <= p[0] < 0.043 else 0.0  # noqa: E731
    xy, z, e = measured(f, boxes)
    shift = edge_shift(f, xy, z, e)
    margins = [edge_margin(f + c, xy, z, e)[1] for c in CANDIDATES]
    _, after = edge_margin(f + shift, xy, z, e)
    assert margins[0] < after == max(margins) < 0.0


@settings(max_examples=50, deadline=None)
@given(
    v=st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2)),
    omega=st.floats(-1.0, 1.0),
    dt=st.floats(0.0, 1.0),
)
def test_planted_before_undoes_the_support_motion(v, omega: float, dt: float) -> None:
    """The next step's footholds are mapped back a support phase by the inverse motion."""
    pts = np.array([[0.2, -0.15], [0.0, 0.3], [-0.25, 0.1]])
    there = support_motion(pts, np.array(v), omega, dt)
    np.testing.assert_allclose(planted_before(there, np.array(v), omega, dt), pts, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    yaw=st.floats(-3.0, 3.0),
    offset=st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0)),
    shift=st.tuples(st.floats(-0.03, 0.03), st.floats(-0.03, 0.03)),
)
def test_a_world_shift_moves_the_prediction_by_as_much(yaw, offset, shift) -> None:
    """A world shift turned into the body frame by `world_yaw` moves the eqs. 6-10 foothold
    by that shift: world_xy - shift_xy is the gait's own prediction."""
    o_b, a_b = np.array([-0.1, -0.2]), np.array([0.15, 0.2])
    turn = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    o_w, a_w = o_b @ turn.T + offset, a_b @ turn.T + offset
    td = np.array([[0.3, -0.12]])
    frame = (o_b, a_b, o_w, a_w)
    moved = td + np.array(shift) @ rot2(world_yaw(*frame))
    np.testing.assert_allclose(
        predict_footholds(*frame, moved) - predict_footholds(*frame, td), [shift], atol=1e-12
    )


# A blind foothold beyond a drop lands on its lower side (D33), as data: PhantomX step-down's
# step 7 of leg 1. The platform (50 mm) measured up to a swing path point at x = 0.85 m, its
# edge at 0.86, the floor (2 mm) measured only in the leg's next foothold grid at 1.10-1.15;
# the foothold at 0.925 lies in the shadow between.
PLATFORM_Z, FLOOR_Z = 0.05, 0.002  # m
TOP_XY = np.array([[0.85, -0.167], [0.77, -0.15], [0.74, -0.2]])  # m, the platform's points
FLOOR_XY = probe_points(np.array([[1.125, -0.151]]))  # m, the floor's
SHADOWED = np.array([0.925, -0.152])  # m, the foothold
REACH = 0.2  # m, a stride of the PhantomX (2 S_s)


def remembered(top_xy: np.ndarray, floor_z: float = FLOOR_Z) -> tuple[np.ndarray, np.ndarray]:
    """The terrain memory: the platform's points `top_xy` and the floor grid at `floor_z`."""
    xy = np.vstack([top_xy, FLOOR_XY])
    return xy, np.concatenate([np.full(len(top_xy), PLATFORM_Z), np.full(len(FLOOR_XY), floor_z)])


def test_a_foothold_in_a_drops_shadow_takes_the_lower_side() -> None:
    xy, z = remembered(TOP_XY)
    assert shadow_floor(SHADOWED, PLATFORM_Z, xy, z, REACH) == FLOOR_Z


def test_the_lowest_of_the_lower_side_is_taken() -> None:
    xy, z = remembered(TOP_XY)
    z[len(TOP_XY)] = -0.01  # a dip at the floor grid's near corner
    assert shadow_floor(SHADOWED, PLATFORM_Z, xy, z, REACH) == -0.01


def test_no_drop_keeps_the_support_height() -> None:
    """Nothing lower within the reach, a drop of less than EDGE_M (two views' noise), a leg on
    the floor behind a box (the box is higher, not lower): no lower side (nan)."""
    xy, z = remembered(TOP_XY)
    assert np.isnan(shadow_floor(SHADOWED, PLATFORM_Z, xy, z, 0.17))
    xy, z = remembered(TOP_XY, floor_z=PLATFORM_Z - 0.9 * EDGE_M)
    assert np.isnan(shadow_floor(SHADOWED, PLATFORM_Z, xy, z, REACH))
    xy, z = remembered(TOP_XY)
    assert np.isnan(shadow_floor(SHADOWED, FLOOR_Z, xy, z, REACH))


def test_a_foothold_near_the_upper_side_may_stand_on_the_edge() -> None:
    """The upper side measured within SAFE_M of the foothold (course: 20 mm short of the
    platform's north edge): the foothold may be on the edge, its support height is kept."""
    for d in (0.5 * SAFE_M, 0.99 * SAFE_M):
        xy, z = remembered(np.vstack([TOP_XY, SHADOWED - [d, 0.0]]))
        assert np.isnan(shadow_floor(SHADOWED, PLATFORM_Z, xy, z, REACH))
    xy, z = remembered(np.vstack([TOP_XY, SHADOWED - [1.01 * SAFE_M, 0.0]]))
    assert shadow_floor(SHADOWED, PLATFORM_Z, xy, z, REACH) == FLOOR_Z


@settings(max_examples=100, deadline=None)
@given(
    xy=st.lists(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)), min_size=1, max_size=30),
    z=st.lists(st.floats(-0.1, 0.1), min_size=30, max_size=30),
    lift=st.floats(-0.1, 0.1),
)
def test_the_lower_side_is_a_drop_below_the_support(xy, z, lift: float) -> None:
    """Any memory: a lower side found is a remembered height within the reach, more than EDGE_M
    below the support height, and no point not that low stands within SAFE_M of the foothold."""
    pts, heights = np.array(xy), np.array(z[: len(xy)])
    got = shadow_floor(np.zeros(2), lift, pts, heights, REACH)
    d = np.hypot(*pts.T)
    if np.isnan(got):
        return
    assert got < lift - EDGE_M
    assert got in heights[d < REACH]
    assert not ((heights >= lift - EDGE_M) & (d < SAFE_M)).any()


# A foothold's height filled from the memory comes from its own side of a remembered edge
# (D33): shaped on PhantomX step-down, sim seed 2, leg 3's step-11 foothold moved back to 5 mm
# past the drop's edge (x = 0.86 m), the platform remembered 10 mm behind it; here a probe
# grid measured both sides of the drop (in that run none did: no edge was remembered).
PAST_EDGE = np.array([0.865, -0.15])  # m, the foothold
BEHIND, AHEAD = np.array([0.855, -0.15]), np.array([0.872, -0.152])  # m, platform and floor


def drop_edges() -> EdgeMemory:
    """The remembered edges of one probe grid over the drop (its jumps at x = 0.854-0.866)."""
    return probed(np.array([[0.866, -0.15]]), wall_at(0.86, PLATFORM_Z, FLOOR_Z))[2]


def test_a_foothold_past_an_edge_takes_its_own_sides_height() -> None:
    """Both sides remembered within MEMORY_RADIUS_M: the floor's height, not the platform's
    (the highest, as before the rule and with no edge remembered)."""
    xy, z = np.array([BEHIND, AHEAD]), np.array([PLATFORM_Z, FLOOR_Z])
    assert fill_height(PAST_EDGE, xy, z, drop_edges(), MEMORY_RADIUS_M) == FLOOR_Z
    assert fill_height(PAST_EDGE, xy, z, EdgeMemory(), MEMORY_RADIUS_M) == PLATFORM_Z
    on_top = PAST_EDGE - [0.01, 0.0]  # a foothold on the platform keeps the platform's
    assert fill_height(on_top, xy, z, drop_edges(), MEMORY_RADIUS_M) == PLATFORM_Z


def test_only_the_far_side_remembered_leaves_it_unknown() -> None:
    """The platform alone near: no height (the blind rules apply)."""
    got = fill_height(PAST_EDGE, BEHIND[None], np.array([PLATFORM_Z]), drop_edges(), 0.012)
    assert np.isnan(got)


def test_an_edge_ends_where_its_probes_do() -> None:
    """One remembered jump: a point beside its end (the line to it passes the bisector more
    than half a pitch from the probes' midpoint) is not across it; one beside it is."""
    pair = EdgeMemory(
        np.array([[[0.866, -0.15], [0.854, -0.15]]]), np.array([[FLOOR_Z, PLATFORM_Z]])
    )
    points = np.array(
        [[0.855, -0.15 + 0.55 * PROBE_PITCH_M], [0.855, -0.15 + 0.45 * PROBE_PITCH_M]]
    )
    at, step = np.array([0.865, -0.15 + 0.5 * PROBE_PITCH_M]), np.array([0.0, 0.1 * PROBE_PITCH_M])
    assert across(at + step, points, pair).tolist() == [False, False]
    assert across(at - step, points, pair).tolist() == [True, True]
    assert across(at, points, pair).tolist() == [False, True]


@settings(max_examples=100, deadline=None)
@given(
    xy=st.lists(st.tuples(st.floats(-0.03, 0.03), st.floats(-0.03, 0.03)), min_size=1, max_size=30),
    z=st.lists(st.floats(-0.1, 0.1), min_size=30, max_size=30),
    edge=st.tuples(st.floats(-0.02, 0.02), st.floats(-3.2, 3.2)),
)
def test_with_no_edge_the_fill_is_as_before(xy, z, edge) -> None:
    """Any memory: no edge remembered, the highest point within MEMORY_RADIUS_M (as
    `TerrainMemory.filled`); with one, a remembered height no higher than that."""
    pts, heights = np.array(xy), np.array(z[: len(xy)])
    memory = TerrainMemory()
    memory.add(pts, heights)
    before = memory.filled(np.zeros((1, 2)), np.full(1, np.nan))[0]
    got = fill_height(np.zeros(2), pts, heights, EdgeMemory(), MEMORY_RADIUS_M)
    assert got == before or (np.isnan(got) and np.isnan(before))
    offset, yaw = edge
    d = np.array([np.cos(yaw), np.sin(yaw)]) * 0.5 * PROBE_PITCH_M
    centre = np.array([offset, 0.0])
    one = EdgeMemory(np.array([[centre - d, centre + d]]), np.array([[0.0, 0.05]]))
    cut = fill_height(np.zeros(2), pts, heights, one, MEMORY_RADIUS_M)
    assert np.isnan(cut) or (cut in heights and cut <= before)
