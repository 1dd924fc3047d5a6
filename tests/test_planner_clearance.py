"""Swing clearance along the path (paper sec. 3.1.1): the raised swing passes over every point
it reports clear, its boundary conditions hold, flat ground changes nothing; the terrain
memory; the path points."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.planner.clearance import (
    CLEARANCE_M,
    MEMORY_RADIUS_M,
    OBSTACLE_M,
    PATH_POINTS,
    SIDE_M,
    TerrainMemory,
    clear_swing,
    clearance_needs,
    path_fractions,
    path_points,
    raised_by,
    uncleared,
)
from services.planner.heights import StepHeights, step_heights
from services.planner.planner import plan
from shared.config import Gait

GAIT = Gait()
LIFT_OFF, TOUCHDOWN = np.array([0.20, -0.15]), np.array([0.30, -0.13])  # m, ground frame


def path_of(h: StepHeights):
    return plan(LIFT_OFF, TOUCHDOWN, h)


def z_over(h: StepHeights, fraction: float) -> float:
    """The path's foot height where it is `fraction` of the way from lift-off to touchdown,
    found on the path itself (bisection of s over its monotone progress along the line)."""
    path, d = path_of(h), TOUCHDOWN - LIFT_OFF
    along = lambda s: float((path.at(s)[:2] - LIFT_OFF) @ d / (d @ d))  # noqa: E731
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if along(mid) < fraction else (lo, mid)
    return float(path.at(0.5 * (lo + hi))[2])


heights_m = st.floats(-0.05, 0.05)
terrain = st.lists(
    st.one_of(st.floats(-0.06, 0.09), st.just(float("nan"))),
    min_size=PATH_POINTS,
    max_size=PATH_POINTS,
)


@settings(max_examples=60, deadline=None)
@given(lift=heights_m, end=heights_m, ground=terrain)
def test_the_raised_path_clears_what_it_reports_clear(lift: float, end: float, ground: list):
    h = step_heights(lift, end, GAIT)
    t = np.array(ground)
    raised = clear_swing(h, t)
    need = clearance_needs(h, t)
    fractions = path_fractions()
    clear = [z_over(raised, f) >= n - 1e-6 for f, n in zip(fractions, need, strict=True)]
    assert raised.short == len(clear) - sum(clear) == uncleared(raised, t)
    # eq. 5's boundary conditions: the ends where they were, at rest
    path = path_of(raised)
    assert path.at(0.0) == pytest.approx([*LIFT_OFF, lift], abs=1e-12)
    assert path.at(1.0) == pytest.approx([*TOUCHDOWN, h.end_z], abs=1e-12)
    for s in (0.0, 1.0):
        assert path.at(s, 1) == pytest.approx(np.zeros(3), abs=1e-9)
        assert path.at(s, 2) == pytest.approx(np.zeros(3), abs=1e-6)
    assert (raised.lift_z, raised.end_z, raised.known) == (h.lift_z, h.end_z, h.known)
    assert raised.start_z >= h.start_z and raised.over_z >= h.over_z and raised.apex_z >= h.apex_z


@pytest.mark.parametrize("where", range(PATH_POINTS))
@pytest.mark.parametrize("height", [0.01, 0.04, 0.07])
def test_a_box_anywhere_under_the_path_is_cleared(where: int, height: float) -> None:
    h = step_heights(0.0, 0.0, GAIT)
    t = np.zeros(PATH_POINTS)
    t[where] = height
    raised = clear_swing(h, t)
    assert raised.short == 0
    for f in path_fractions()[max(0, where - 2) : where + 3]:  # the point and its neighbours
        assert z_over(raised, f) >= height + CLEARANCE_M - 1e-6


def test_flat_and_noisy_ground_changes_nothing() -> None:
    h = step_heights(0.0, 0.002, GAIT)
    noise = np.random.default_rng(1).uniform(-OBSTACLE_M, OBSTACLE_M, PATH_POINTS) + 0.002
    assert clear_swing(h, noise) is h
    assert clear_swing(h, np.full(PATH_POINTS, np.nan)) is h  # nothing known: nothing to do


def test_a_step_up_clears_its_own_edge_without_a_raise() -> None:
    """The terrain between the ends (a step up's riser and top) is no obstacle: the sec. 3.1.3
    rules (rise first) already clear it."""
    h = step_heights(0.0, 0.04, GAIT)
    t = np.where(path_fractions() > 0.5, 0.04, 0.0)
    assert clear_swing(h, t) is h


def test_a_cut_back_raise_counts_what_it_leaves() -> None:
    h = step_heights(0.0, 0.0, GAIT)
    t = np.zeros(PATH_POINTS)
    t[PATH_POINTS // 2] = 0.08
    raised = clear_swing(h, t)
    half = raised_by(h, raised, 0.5)
    assert half.apex_z == pytest.approx(0.5 * (h.apex_z + raised.apex_z))
    assert uncleared(half, t) > 0 == uncleared(raised, t)


def test_path_points_zigzag_along_the_line() -> None:
    pts = path_points(LIFT_OFF, TOUCHDOWN)
    d = (TOUCHDOWN - LIFT_OFF) / np.linalg.norm(TOUCHDOWN - LIFT_OFF)
    side = (pts - LIFT_OFF) @ np.array([-d[1], d[0]])
    assert side == pytest.approx(SIDE_M * (np.arange(PATH_POINTS) % 3 - 1.0))
    along = (pts - LIFT_OFF) @ d / np.linalg.norm(TOUCHDOWN - LIFT_OFF)
    assert along == pytest.approx(path_fractions())


def test_terrain_memory_fills_unknown_points_from_measured_ones() -> None:
    memory = TerrainMemory()
    memory.add(np.array([[1.0, 0.0], [1.0, 0.005], [2.0, 0.0]]), np.array([0.01, 0.03, np.nan]))
    xy = np.array([[1.0, 0.0], [1.0 + 2 * MEMORY_RADIUS_M, 0.0], [2.0, 0.0], [1.001, 0.0]])
    z = np.array([0.002, np.nan, np.nan, np.nan])
    filled = memory.filled(xy, z)
    assert filled[0] == 0.002  # measured now: kept
    assert np.isnan(filled[1]) and np.isnan(filled[2])  # nothing near / only unknown there
    assert filled[3] == 0.03  # the highest near point
