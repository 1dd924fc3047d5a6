"""Scenario terrain: the pure true-height function, and the pybullet bodies built from it."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.sim.terrain import TerrainError, build_terrain, terrain_height
from services.sim.world import World
from shared.config import RobotConfig

BOX = {"type": "box", "center_m": [0.6, 0.0, 0.025], "size_m": [0.4, 1.0, 0.05], "yaw_deg": 30}
RAMP_X = {
    "type": "ramp",
    "start_x_m": 2.0,
    "length_m": 1.0,
    "width_m": 1.5,
    "angle_deg": 10,
    "top_m": 0.1,
    "y_m": 0.5,
    "axis": "x",
}
RAMP_Y = {  # too short to reach its top: a slope that ends in a face leaning back down
    "type": "ramp",
    "start_y_m": 2.0,
    "length_m": 1.0,
    "width_m": 1.0,
    "angle_deg": 20,
    "top_m": 0.5,
    "x_m": -1.0,
    "axis": "y",
}
RUBBLE = {
    "type": "rubble",
    "seed": 3,
    "count": 30,
    "area_m": [[0.4, -3.0], [2.0, -1.0]],
    "size_m": [0.05, 0.12],
    "height_m": [0.01, 0.04],
}
FIELD = {
    "type": "heightfield",
    "origin_m": [-3.0, -3.0],
    "cell_m": 0.1,
    "heights_m": [[0.0, 0.1, 0.0], [0.05, 0.0, 0.08]],  # 2 rows (y) x 3 columns (x)
}


def h(entries: list[dict], x: float, y: float) -> float:
    return float(terrain_height(build_terrain(entries), x, y))


def test_floor_only_is_zero_everywhere() -> None:
    assert np.all(terrain_height(build_terrain([]), np.linspace(-5, 5, 11), 0.3) == 0.0)


def test_box_height_is_its_top_over_its_rotated_footprint() -> None:
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    inside = (0.6 + 0.19 * c - 0.49 * s, 0.19 * s + 0.49 * c)  # near a corner, in box axes
    outside = (0.6 + 0.21 * c, 0.21 * s)  # just past the end face
    assert h([BOX], *inside) == pytest.approx(0.05)
    assert h([BOX], *outside) == 0.0
    assert h([BOX], 0.6 + 0.45, 0.0) == 0.0  # inside the unrotated footprint only


def test_ramp_rises_at_its_angle_to_its_top_then_stays_flat() -> None:
    t = math.tan(math.radians(10))
    assert h([RAMP_X], 1.99, 0.5) == 0.0
    assert h([RAMP_X], 2.3, 0.5) == pytest.approx(0.3 * t)
    assert h([RAMP_X], 2.3, 1.24) == pytest.approx(0.3 * t)  # across: constant
    assert h([RAMP_X], 2.3, 1.26) == 0.0  # beyond its width
    assert h([RAMP_X], 2.0 + 0.1 / t + 0.01, 0.5) == pytest.approx(0.1)
    assert h([RAMP_X], 2.99, 0.5) == pytest.approx(0.1)
    assert h([RAMP_X], 3.01, 0.5) == 0.0  # length_m is the whole ramp


def test_ramp_along_y_without_its_top_ends_in_a_leaning_face() -> None:
    t = math.tan(math.radians(20))
    rise = 1.0 * t
    assert h([RAMP_Y], -1.0, 2.5) == pytest.approx(0.5 * t)
    assert h([RAMP_Y], -0.51, 2.999) == pytest.approx(0.999 * t)
    lean = rise * t
    assert h([RAMP_Y], -1.0, 3.0 + lean / 2) == pytest.approx(rise / 2)
    assert h([RAMP_Y], -1.0, 3.0 + lean + 0.001) == 0.0


def test_heightfield_interpolates_on_bullets_triangles() -> None:
    assert h([FIELD], -3.0, -3.0) == 0.0
    assert h([FIELD], -2.9, -3.0) == pytest.approx(0.1)
    assert h([FIELD], -3.0, -2.9) == pytest.approx(0.05)
    assert h([FIELD], -2.8, -2.9) == pytest.approx(0.08)
    # Cell (0, 0) is split along the diagonal from sample (1, 0) to sample (0, 1).
    assert h([FIELD], -2.95, -2.95) == pytest.approx((0.1 + 0.05) / 2)
    assert h([FIELD], -2.98, -2.98) == pytest.approx(0.2 * 0.1 + 0.2 * 0.05)


def test_rubble_is_seeded_and_inside_its_area() -> None:
    a, b = build_terrain([RUBBLE]), build_terrain([RUBBLE])
    assert a == b and len(a.boxes) == 30
    other = build_terrain([{**RUBBLE, "seed": 4}])
    assert other.boxes != a.boxes
    for box in a.boxes:
        assert 0.4 <= box.center[0] <= 2.0 and -3.0 <= box.center[1] <= -1.0
        assert min(box.size[:2]) >= 0.05 and max(box.size[:2]) <= 0.12
        assert 0.01 <= box.size[2] <= 0.04 and box.center[2] == box.size[2] / 2


@given(st.floats(-1.0, 4.0), st.floats(-4.0, 4.0))
def test_height_is_the_max_of_its_parts(x: float, y: float) -> None:
    parts = [BOX, RAMP_X, RAMP_Y, RUBBLE]
    assert h(parts, x, y) == max(h([e], x, y) for e in parts)


def test_bad_entries_are_named() -> None:
    with pytest.raises(TerrainError, match=r"terrain\[0\].*ramp"):
        build_terrain([{**RAMP_X, "axis": "z"}])
    with pytest.raises(TerrainError, match=r"terrain\[1\]"):
        build_terrain([BOX, {"type": "box", "center_m": [0, 0, 0]}])


FIELD_BIG = np.random.default_rng(5).uniform(0.0, 0.1, (12, 15)).tolist()
PROBE_RADIUS_M, PROBE_ABOVE_M, STEP_REACH_M = 0.0005, 0.002, 0.003


def test_pybullet_terrain_surface_is_the_true_height() -> None:
    """Probe the pybullet terrain with a small sphere just above the true height: the nearest
    surface point must lie on the true height (rays are imprecise on rotated boxes; the
    closest-point query is exact). Points within reach of a step or steep face are left out,
    where the nearest surface may be that face."""
    terrain = build_terrain([BOX, RAMP_X, RAMP_Y, RUBBLE, {**FIELD, "heights_m": FIELD_BIG}])
    world = World(RobotConfig(), terrain)
    c = world.c
    try:
        p.resetBasePositionAndOrientation(world.robot, [0, 0, 5], [0, 0, 0, 1], physicsClientId=c)
        sphere = p.createCollisionShape(p.GEOM_SPHERE, radius=PROBE_RADIUS_M, physicsClientId=c)
        probe = p.createMultiBody(0, sphere, -1, physicsClientId=c)
        xy = np.random.default_rng(0).uniform(-3.5, 3.5, size=(1500, 2))
        z = terrain_height(terrain, xy[:, 0], xy[:, 1])
        d = STEP_REACH_M
        steep = np.zeros(len(xy), bool)
        for a, b in ((d, 0), (-d, 0), (0, d), (0, -d)):
            steep |= np.abs(terrain_height(terrain, xy[:, 0] + a, xy[:, 1] + b) - z) > 2 * d
        assert (~steep).sum() > 1200
        for (x, y), top in zip(xy[~steep], z[~steep], strict=True):
            at = [x, y, top + PROBE_ABOVE_M]
            p.resetBasePositionAndOrientation(probe, at, [0, 0, 0, 1], physicsClientId=c)
            pts = [
                q
                for body in world.terrain_ids
                for q in p.getClosestPoints(probe, body, 0.01, physicsClientId=c)
            ]
            sx, sy, sz = min(pts, key=lambda q: q[8])[6]
            assert sz == pytest.approx(float(terrain_height(terrain, sx, sy)), abs=5e-5)
    finally:
        world.close()


# (ramp, probe points (x, y), expected heights): rising towards -x and -y, then flat tops.
REVERSED_RAMPS = [
    (
        {"start_x_m": 2.2, "length_m": 1.0, "angle_deg": 10, "top_m": 0.1, "axis": "-x"},
        [(2.3, 0.0), (2.1, 0.0), (1.9, 0.0), (1.5, 0.0), (1.21, 0.0), (1.1, 0.0)],
        [0.0, 0.1 * math.tan(math.radians(10)), 0.3 * math.tan(math.radians(10)), 0.1, 0.1, 0.0],
    ),
    (
        {"start_y_m": 0.5, "length_m": 1.0, "angle_deg": 10, "top_m": 0.1, "axis": "-y"},
        [(0.0, 0.6), (0.0, 0.4), (0.0, -0.2), (0.0, -0.6)],
        [0.0, 0.1 * math.tan(math.radians(10)), 0.1, 0.0],
    ),
]


@pytest.mark.parametrize(("ramp", "points", "heights"), REVERSED_RAMPS)
def test_reversed_ramps_rise_towards_minus(ramp: dict, points: list, heights: list) -> None:
    t = build_terrain([{"type": "ramp", "width_m": 1.0, **ramp}])
    xy = np.array(points)
    np.testing.assert_allclose(terrain_height(t, xy[:, 0], xy[:, 1]), heights, atol=1e-9)
