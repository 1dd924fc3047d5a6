"""The leg's reach ceiling (services.planner.reach) against eq. 15 and the joint limits."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from services.planner.reach import REACH_MARGIN_M, ReachCeiling
from shared.config import RobotConfig
from shared.geometry import joint_limits, leg_ik, neutral_feet

CFG = RobotConfig()
CEILING = ReachCeiling.of(CFG)
LO, HI = joint_limits(CFG)
STRIDE_R = (0.09, 0.18)  # m from the hip: where a foot goes over a stride


def solvable(r: float, z: float) -> bool:
    """Eq. 15 reaches the leg-frame point (r, 0, z) within the femur and tibia limits."""
    q, exact = leg_ik(CFG, np.array([r, 0.0, z]))
    return bool(exact) and bool(np.all((q[1:] >= LO[1:3]) & (q[1:] <= HI[1:3])))


@given(st.floats(*STRIDE_R), st.floats(0.001, 0.06))
def test_points_under_the_ceiling_are_reachable(r: float, depth: float) -> None:
    z = float(np.interp(r, CEILING.r, CEILING.z)) - depth
    assert solvable(r, z)


@given(st.floats(*STRIDE_R))
def test_just_over_the_ceiling_the_leg_cannot_follow(r: float) -> None:
    top = float(np.interp(r, CEILING.r, CEILING.z))
    if top < -0.002:  # bounded by the folded leg, not by the grid's top at the hip's height
        assert not solvable(r, top + 0.0015)


def test_the_neutral_stance_fits_and_leaves_room_for_a_swing() -> None:
    feet = neutral_feet(CFG)
    for leg in range(1, 7):
        assert CEILING.headroom(leg, feet[leg - 1 : leg])[0] >= REACH_MARGIN_M
    room = CEILING.apex_room(feet, CFG.gait.step_height_m)
    # the default body height leaves the apex in reach on flat ground
    assert CFG.gait.step_height_m + REACH_MARGIN_M < room <= CFG.gait.body_height_m
