"""Footholds clear of edges (issue 13): the edge rule on plain data. A foothold near a height
jump among the measured points moves onto the flat side, by the least shift that clears it;
flat or unknown ground moves nothing; the reach predicate is obeyed; the plumbing (the next
step's footholds, a world shift in the body frame) is exact."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from services.planner.edges import (
    CANDIDATES,
    EDGE_M,
    MAX_SHIFT_M,
    PROBE_HALF,
    PROBE_PITCH_M,
    SAFE_M,
    TIBIA_SLOPE,
    edge_margin,
    edge_shift,
    probe_points,
)
from services.planner.footholds import predict_footholds, world_yaw
from services.planner.plane import rot2
from services.planner.stride import planted_before, support_motion

PITCH = 0.004  # m, the measured points' grid (finer than the probes: the rule, not sampling)


def measured(centre: np.ndarray, height) -> tuple[np.ndarray, np.ndarray]:
    """A grid of measured points +-60 mm around `centre` with heights `height(xy)`."""
    k = np.arange(-15, 16) * PITCH
    xy = np.stack(np.meshgrid(k, k, indexing="ij"), axis=-1).reshape(-1, 2) + centre
    return xy, np.array([height(p) for p in xy])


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
    xy, z = measured(f, lambda p: 0.02)
    assert np.all(edge_shift(f, xy, z) == 0.0)


def test_unknown_foothold_moves_nothing() -> None:
    f = np.array([0.3, -0.1])
    xy, z = measured(f + np.array([0.2, 0.0]), wall_at(0.5, 0.0, 0.04))  # nothing measured near f
    assert np.all(edge_shift(f, xy, z) == 0.0)


@settings(max_examples=60, deadline=None)
@given(
    gap=st.floats(-0.02, 0.02),  # m, foothold to the wall along x (negative: on the box)
    high=st.floats(2 * EDGE_M, 0.05),  # m, the box's height over the floor
)
def test_a_foothold_by_a_wall_moves_clear_of_it_along_x(gap: float, high: float) -> None:
    f = np.array([0.4, 0.1])
    xy, z = measured(f, wall_at(f[0] + gap, 0.0, high))
    shift = edge_shift(f, xy, z)
    moved = f + shift
    h, margin = edge_margin(moved, xy, z)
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
        assert margin > edge_margin(f, xy, z)[1]


def test_a_corner_moves_diagonally_off_both_walls() -> None:
    f = np.array([0.0, 0.0])
    box = lambda p: 0.01 if p[0] >= 0.005 and p[1] >= 0.005 else 0.0  # noqa: E731
    xy, z = measured(f, box)
    shift = edge_shift(f, xy, z)
    assert edge_margin(f + shift, xy, z)[1] >= 0.0
    assert shift[0] < 0.0 and shift[1] < 0.0  # onto the floor, away from the box


def test_a_shift_the_reach_refuses_is_not_taken() -> None:
    f = np.array([0.4, 0.1])
    xy, z = measured(f, wall_at(f[0] + 0.008, 0.0, 0.01))  # a 10 mm box's side 8 mm ahead
    free = edge_shift(f, xy, z)
    assert free[0] < 0.0 and edge_margin(f + free, xy, z)[1] >= 0.0  # back, clear
    ahead = edge_shift(f, xy, z, fits=lambda s: s[0] >= 0.0)
    fitting = [c for c in CANDIDATES if c[0] >= 0.0]
    best = max(edge_margin(f + c, xy, z)[1] for c in fitting)
    assert ahead[0] >= 0.0 and edge_margin(f + ahead, xy, z)[1] == best
    assert np.all(edge_shift(f, xy, z, fits=lambda s: False) == 0.0)


def test_a_narrow_gap_takes_the_best_it_can() -> None:
    """Between two 20 mm wide boxes 30 mm apart no point is clear: the move goes to the
    candidate with the largest margin."""
    f = np.array([0.0, 0.0])
    boxes = lambda p: 0.04 if -0.027 <= p[0] < -0.007 or 0.023 <= p[0] < 0.043 else 0.0  # noqa: E731
    xy, z = measured(f, boxes)
    shift = edge_shift(f, xy, z)
    margins = [edge_margin(f + c, xy, z)[1] for c in CANDIDATES]
    _, after = edge_margin(f + shift, xy, z)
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
