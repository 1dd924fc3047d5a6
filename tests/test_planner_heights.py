"""Height rules (sec. 3.1.3) and the body height."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.legs.core import tilt_feet
from services.planner.heights import (
    BodyHeight,
    body_height_target,
    declared_flat,
    foot_height_from_terrain,
    footing,
    plan_z_row,
    step_heights,
)
from services.planner.plane import to_world
from shared.config import RobotConfig
from shared.messages import BLIND, FLAT, FOOTINGS, MEASURED

G = RobotConfig().gait
S_H, MAX_UP = G.step_height_m, G.max_step_up_m

# (case, last support height, terrain at the foothold or None, rule)
RULES = [
    ("flat", 0.0, 0.0, "same"),
    ("step up", 0.0, 0.05, "up"),
    ("step up at the limit", 0.0, MAX_UP, "up"),
    ("step down", 0.05, 0.0, "down"),
    ("big step down is accepted", 0.1, 0.0, "down"),
    ("unknown", 0.02, None, "unknown"),
    ("too high is rejected", 0.0, MAX_UP + 0.005, "unknown"),
]


@pytest.mark.parametrize(("case", "lift", "terrain", "rule"), RULES, ids=[r[0] for r in RULES])
def test_height_rules(case: str, lift: float, terrain: float | None, rule: str) -> None:
    h = step_heights(lift, terrain, G)
    assert h.lift_z == lift
    if rule == "unknown":  # keep the last support height of that leg
        assert not h.known
        assert (h.start_z, h.end_z) == (lift, lift)
    else:
        assert h.known
        assert h.end_z == terrain  # only the end (touchdown) height follows the terrain
    if rule == "up":  # the start is raised to the end height at once
        assert h.start_z == h.end_z > lift
    if rule == "down":  # the start is kept until the step ends
        assert h.start_z == lift > h.end_z
    # the step height is raised by the observed rise: S_h above the higher end
    assert h.apex_z == pytest.approx(max(lift, h.end_z) + S_H)
    assert h.apex_z - lift == pytest.approx(S_H + max(0.0, h.end_z - lift))


def test_a_blind_foothold_beyond_a_drop_lands_on_its_lower_side() -> None:
    """An unknown end with a lower side given (`edges.shadow_floor`) lands there, the travel
    kept at the support height until it drops straight down; still not known (blind)."""
    h = step_heights(0.05, None, G, lower_z=0.002)
    assert (h.lift_z, h.start_z, h.over_z, h.end_z) == (0.05, 0.05, 0.05, 0.002)
    assert h.apex_z == pytest.approx(0.05 + S_H)
    assert not h.known and FOOTINGS[footing(h, False)] == FOOTINGS[BLIND]
    assert step_heights(0.05, 0.03, G, lower_z=0.002).end_z == 0.03  # a measurement wins


# Never step blind, as data: (case, terrain at the foothold or None, on declared-flat ground,
# footing). Only a height the rules accept is measured; a rejected rise is no better than none.
FOOTING_RULES = [
    ("measured", 0.01, False, MEASURED),
    ("measured on declared-flat ground", 0.01, True, MEASURED),
    ("unknown on declared-flat ground", None, True, FLAT),
    ("unknown elsewhere", None, False, BLIND),
    ("too high elsewhere", MAX_UP + 0.005, False, BLIND),
    ("too high on declared-flat ground", MAX_UP + 0.005, True, FLAT),
]


@pytest.mark.parametrize(
    ("case", "terrain", "flat", "code"), FOOTING_RULES, ids=[r[0] for r in FOOTING_RULES]
)
def test_footing_of_a_landing(case: str, terrain: float | None, flat: bool, code: int) -> None:
    assert FOOTINGS[footing(step_heights(0.0, terrain, G), flat)] == FOOTINGS[code]


def test_declared_flat_ground_is_a_disc_around_the_start() -> None:
    start, r = np.array([1.0, -2.0]), 0.4
    xy = start + np.array([[0.0, 0.0], [0.4, 0.0], [0.0, -0.39], [0.3, 0.3], [0.0, 0.41]])
    assert declared_flat(xy, start, r).tolist() == [True, True, True, False, False]
    assert not declared_flat(xy, start, 0.0)[1:].any()  # 0: nothing declared (but the centre)


def test_terrain_height_goes_through_the_body_frame() -> None:
    """World (estimate frame) terrain -> body frame with the pose z -> planner frame."""
    pose = np.array([1.0, 2.0, 0.135, 0.7])  # the estimate sits 15 mm above the planner's frame
    body_z, level = 0.12, plan_z_row((0.0, 0.0))
    z = foot_height_from_terrain(0.04, np.array([1.1, 2.05]), pose, body_z, level)
    assert z - body_z == pytest.approx(0.04 - pose[2])  # the same body-frame height


TILT_CASES = [(0.0, 0.0), (-8.0, 0.0), (-5.0, 4.0), (3.0, -10.0)]  # (roll, pitch) deg
ANGLE = st.floats(-0.2, 0.2)  # rad


def check_round_trip(tilt: np.ndarray, p: np.ndarray) -> None:
    """A foot the legs put at plan-frame point p, the body level (what the tilt controller
    aims for): it stands at the world height of `tilt_feet` of p; the planner turns that
    height back into p's."""
    pose = np.array([0.5, -0.3, 0.2, 0.4])  # x y z yaw
    body_z = 0.17
    level = tilt_feet(p, *tilt)
    world_xy = to_world(pose[[0, 1, 3]], level[None, :2])[0]
    z = foot_height_from_terrain(pose[2] + level[2], world_xy, pose, body_z, plan_z_row(tilt))
    assert z - body_z == pytest.approx(p[2], abs=1e-12)


@pytest.mark.parametrize("tilt", TILT_CASES)
def test_terrain_on_a_slope_reads_where_the_legs_put_the_foot(tilt: tuple[float, float]) -> None:
    for p in ([0.14, 0.16, -0.095], [-0.2, -0.15, -0.12]):
        check_round_trip(np.radians(tilt), np.array(p))


@given(ANGLE, ANGLE, st.floats(-0.3, 0.3), st.floats(-0.3, 0.3))
def test_plan_frame_round_trip_holds_at_any_tilt(tr: float, tp: float, x: float, y: float) -> None:
    check_round_trip(np.array([tr, tp]), np.array([x, y, -0.1]))


BODY_CASES = [  # (support heights, the rule that binds): mean + H, or apex room over the max
    ([0.0, 0.01, 0.0, 0.0, 0.01, 0.005], "mean"),
    ([0.0, 0.05, 0.0, 0.0, 0.05, 0.02], "room"),
]


@pytest.mark.parametrize(("ground", "rule"), BODY_CASES)
def test_body_target_is_clearance_above_the_mean_and_room_over_the_highest(
    ground: list[float], rule: str
) -> None:
    z, room = np.array(ground), G.body_height_m - 0.01  # m: 10 mm short of H, the max binds
    target = body_height_target(z, G, room)
    assert target >= z.mean() + G.body_height_m and target >= z.max() + room
    bound = z.mean() + G.body_height_m if rule == "mean" else z.max() + room
    assert target == pytest.approx(bound)


def test_body_height_moves_smoothly_and_never_jumps() -> None:
    body = BodyHeight(0.10, 0.13)
    s = np.linspace(0.0, 1.0, 201)
    z = np.array([body.at(x) for x in s])
    assert z[0] == 0.10 and z[-1] == pytest.approx(0.13)
    assert np.all(np.diff(z) >= 0)
    assert np.max(np.abs(np.diff(z))) < 0.03 * 2 / 200  # bounded slope (min-jerk peak 1.875)
    # a new target half way continues from where the body is
    mid = body.retargeted(0.5, 0.09)
    assert mid.at(0.5) == pytest.approx(body.at(0.5))
    assert mid.at(1.0) == pytest.approx(0.09)
    assert mid.settled().at(0.0) == pytest.approx(0.09)
    # replanned before anything was published: same start, new end
    assert body.replanned(0.2).at(0.0) == 0.10 and body.replanned(0.2).at(1.0) == pytest.approx(0.2)
