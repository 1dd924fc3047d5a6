"""Leg motion controller core (sec. 3.2, eq. 15): tilt, reach clamping, IK, limits, rate limit,
never NaN, stale hold."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from services.legs.core import (
    LegController,
    LegModel,
    LegState,
    clamp_to_reach,
    clip_to_limits,
    rate_limit,
    solve_joints,
    tilt_feet,
)
from shared.config import RobotConfig
from shared.geometry import (
    body_fk,
    clamp_tilt,
    joint_limits,
    leg_fk,
    leg_to_body,
    neutral_feet,
    rot_rpy,
)

CFG = RobotConfig()
MODEL = LegModel.of(CFG)
LEG = CFG.leg
LO, HI = joint_limits(CFG)
NEUTRAL = neutral_feet(CFG)
DT = CFG.control_period_s

MIN_REACH, MAX_REACH = abs(LEG.femur_m - LEG.tibia_m), LEG.femur_m + LEG.tibia_m


def settle(ctrl: LegController, feet: np.ndarray, tilt: tuple[float, float] | None, n: int = 60):
    """Run enough ticks for the rate limiter to arrive."""
    for _ in range(n):
        out = ctrl.update(DT, feet, tilt)
    return out


def femur_distance(feet_leg: np.ndarray) -> np.ndarray:
    r = np.hypot(feet_leg[..., 0], feet_leg[..., 1]) - LEG.coxa_m
    return np.hypot(r, feet_leg[..., 2] - LEG.coxa_drop_m)


# --- IK / FK over the workspace ---------------------------------------------------------------

leg_angles = st.tuples(
    st.floats(LO[0], HI[0]), st.floats(LO[1], HI[1]), st.floats(LO[2], HI[2])
).map(np.array)


@settings(max_examples=200, deadline=None)
@given(st.lists(leg_angles, min_size=6, max_size=6))
def test_legs_ik_fk_round_trip_over_the_workspace(qs: list[np.ndarray]) -> None:
    q = np.concatenate(qs)
    feet_leg = leg_fk(CFG, q.reshape(6, 3))
    # The workspace: the foot ahead of the coxa axis (behind it, atan2 picks coxa + pi).
    reach = np.einsum(
        "ni,ni->n", feet_leg[:, :2], np.column_stack([np.cos(q[::3]), np.sin(q[::3])])
    )
    assume(np.all(reach > 1e-3))
    feet = leg_to_body(CFG, feet_leg)
    q_back, unreachable, limited = solve_joints(MODEL, feet)
    assert not unreachable.any() and not limited.any()
    np.testing.assert_allclose(body_fk(CFG, q_back), feet, atol=1e-9)
    np.testing.assert_allclose(q_back, q, atol=1e-6)


points = st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(-0.6, 0.6)).map(np.array)


@settings(max_examples=300, deadline=None)
@given(points)
def test_legs_clamp_lands_on_the_annulus_and_keeps_reachable_targets(p: np.ndarray) -> None:
    clamped, unreachable = clamp_to_reach(CFG, p)
    d, d_clamped = femur_distance(p), femur_distance(clamped)
    assert bool(unreachable) == (d < MIN_REACH or d > MAX_REACH)
    if not unreachable:
        np.testing.assert_array_equal(clamped, p)
    # Outside the coxa axis the clamp is exact: on the annulus, same coxa angle and direction.
    assume(np.hypot(p[0], p[1]) > LEG.coxa_m + MIN_REACH)
    assert MIN_REACH - 1e-12 <= d_clamped <= MAX_REACH + 1e-12
    assert math.isclose(math.atan2(clamped[1], clamped[0]), math.atan2(p[1], p[0]), abs_tol=1e-9)


@settings(max_examples=200, deadline=None)
@given(st.lists(points, min_size=6, max_size=6))
def test_legs_any_target_gives_finite_joints_within_limits(ps: list[np.ndarray]) -> None:
    q, _, _ = solve_joints(MODEL, NEUTRAL + np.array(ps))
    assert np.all(np.isfinite(q))
    assert np.all((q >= LO) & (q <= HI))


C, S = math.cos(0.5), math.sin(0.5)
# Leg-frame targets out of reach, and where the clamp must put them (leg 1 = row 0).
UNREACHABLE_CASES = [
    # straight out at the femur height: fully stretched, q2 = q3 = 0
    ([0.5, 0.0, LEG.coxa_drop_m], [LEG.coxa_m + MAX_REACH, 0.0, LEG.coxa_drop_m]),
    # far below the femur axis: stretched straight down
    ([LEG.coxa_m, 0.0, -1.0], [LEG.coxa_m, 0.0, LEG.coxa_drop_m - MAX_REACH]),
    # far out at 0.5 rad of coxa, 45 deg down from the femur axis
    (
        [(LEG.coxa_m + 0.5) * C, (LEG.coxa_m + 0.5) * S, LEG.coxa_drop_m - 0.5],
        [
            (LEG.coxa_m + MAX_REACH / math.sqrt(2)) * C,
            (LEG.coxa_m + MAX_REACH / math.sqrt(2)) * S,
            LEG.coxa_drop_m - MAX_REACH / math.sqrt(2),
        ],
    ),
]


@pytest.mark.parametrize(("target", "expected"), UNREACHABLE_CASES)
def test_legs_unreachable_target_is_clamped_and_flagged(target, expected) -> None:
    feet = NEUTRAL.copy()
    feet[0] = leg_to_body(CFG, np.tile(target, (6, 1)))[0]
    q, unreachable, limited = solve_joints(MODEL, feet)
    assert unreachable.tolist() == [True, False, False, False, False, False]
    assert not limited.any()
    np.testing.assert_allclose(
        body_fk(CFG, q)[0], leg_to_body(CFG, np.tile(expected, (6, 1)))[0], atol=1e-9
    )


@pytest.mark.parametrize(
    "target",
    [
        [LEG.coxa_m, 0.0, LEG.coxa_drop_m],  # on the femur axis: no direction at all
        [LEG.coxa_m + 0.01, 0.0, LEG.coxa_drop_m],  # inside the inner radius: knee past -150 deg
        [0.0, 0.0, 0.0],  # on the coxa axis
        [-0.3, 0.0, -0.1],  # behind the hip: coxa beyond its limit
    ],
)
def test_legs_degenerate_targets_are_finite_flagged_and_within_limits(target) -> None:
    feet = NEUTRAL.copy()
    feet[0] = leg_to_body(CFG, np.tile(target, (6, 1)))[0]
    q, unreachable, limited = solve_joints(MODEL, feet)
    assert np.all(np.isfinite(q)) and np.all((q >= LO) & (q <= HI))
    assert unreachable[0] or limited[:3].any()
    assert not unreachable[1:].any() and not limited[3:].any()


def test_legs_joint_limits_clip_and_flag() -> None:
    # Leg 1's foot swung 100 deg about its hip: the coxa stops at its 75 deg limit.
    r = np.hypot(*(NEUTRAL[0, :2] - [CFG.body.hip_x_m[0], CFG.body.hip_y_m[0]]))
    yaw = math.radians(CFG.body.hip_yaw_deg[0] + 100.0)
    feet = NEUTRAL.copy()
    feet[0, :2] = [CFG.body.hip_x_m[0] + r * math.cos(yaw), CFG.body.hip_y_m[0] + r * math.sin(yaw)]
    q, unreachable, limited = solve_joints(MODEL, feet)
    assert limited.tolist() == [True] + [False] * 17
    assert not unreachable.any()
    assert q[0] == pytest.approx(math.radians(CFG.joints.coxa_max_deg))


# --- tilt ------------------------------------------------------------------------------------

TILT_CASES = [(0.1, 0.0), (0.0, 0.1), (-0.15, 0.05), (0.08, -0.12)]


@pytest.mark.parametrize(("roll", "pitch"), TILT_CASES)
def test_legs_tilted_stance_offsets_the_planned_feet_in_height(roll, pitch) -> None:
    out = settle(LegController(CFG), NEUTRAL, (roll, pitch))
    assert out.state is LegState.TRACKING and not out.rate_limited.any()
    feet_body = body_fk(CFG, out.joints)
    # x, y as planned; z offset by x sin(pitch) - y sin(roll) (sec. 3.4's height offsets)
    np.testing.assert_allclose(feet_body[:, :2], NEUTRAL[:, :2], atol=1e-9)
    dz = NEUTRAL[:, 0] * math.sin(pitch) - NEUTRAL[:, 1] * math.sin(roll)
    np.testing.assert_allclose(feet_body[:, 2], NEUTRAL[:, 2] + dz, atol=1e-9)


def test_legs_positive_roll_raises_the_left_side_and_positive_pitch_lowers_the_nose() -> None:
    rolled = body_fk(CFG, settle(LegController(CFG), NEUTRAL, (0.1, 0.0)).joints)
    dz = rolled[:, 2] - NEUTRAL[:, 2]
    x, y = NEUTRAL[:, 0], NEUTRAL[:, 1]  # m: a leg off an axis by 10 mm is on a side of it
    assert np.all(dz[y > 0.01] < -0.005) and np.all(dz[y < -0.01] > 0.005)  # left legs extend
    pitched = body_fk(CFG, settle(LegController(CFG), NEUTRAL, (0.0, 0.1)).joints)
    dz = pitched[:, 2] - NEUTRAL[:, 2]
    assert np.all(dz[x > 0.01] > 0.005) and np.all(dz[x < -0.01] < -0.005)  # the front rises


@given(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3))
def test_legs_tilt_offsets_are_the_rotation_to_first_order(roll: float, pitch: float) -> None:
    """The height offsets are the heights of the rotation R^T p about the body origin, up to
    second order in the angles times the feet's lever arms (< 0.3 m); x, y stay as planned."""
    tilted = tilt_feet(NEUTRAL, roll, pitch)
    rotated = NEUTRAL @ rot_rpy(roll, pitch, 0.0)
    np.testing.assert_array_equal(tilted[:, :2], NEUTRAL[:, :2])
    np.testing.assert_allclose(tilted[:, 2], rotated[:, 2], atol=0.3 * (roll**2 + pitch**2) + 1e-15)


# --- time, stale inputs, never NaN -----------------------------------------------------------


def test_legs_rate_limit_moves_each_joint_at_most_the_servo_speed() -> None:
    ctrl = LegController(CFG)
    step = math.radians(CFG.servo.max_speed_dps) * DT
    target, _, _ = solve_joints(MODEL, tilt_feet(NEUTRAL, 0.25, -0.25))
    previous = ctrl.neutral
    for _ in range(int(np.max(np.abs(target - previous)) / step) + 2):
        out = ctrl.update(DT, NEUTRAL, (0.25, -0.25))
        assert np.all(np.abs(out.joints - previous) <= step + 1e-12)
        previous = out.joints
    np.testing.assert_allclose(out.joints, target, atol=1e-12)
    assert not out.rate_limited.any()


def test_legs_rate_limit_reports_the_slowed_joints() -> None:
    q, slowed = rate_limit(np.zeros(3), np.array([0.05, -0.5, 0.2]), 0.1)
    np.testing.assert_allclose(q, [0.05, -0.1, 0.1])
    assert slowed.tolist() == [False, True, True]


def test_legs_waits_in_the_neutral_stance_then_tracks_then_holds() -> None:
    ctrl = LegController(CFG)
    for _ in range(3):
        out = ctrl.update(DT, None, (0.2, 0.2))
        assert out.state is LegState.WAITING
        np.testing.assert_allclose(body_fk(CFG, out.joints), NEUTRAL, atol=1e-12)
    feet = NEUTRAL + np.array([0.01, -0.01, 0.02])
    tracked = settle(ctrl, feet, None)
    assert tracked.state is LegState.TRACKING
    np.testing.assert_allclose(body_fk(CFG, tracked.joints), feet, atol=1e-9)
    for _ in range(3):
        out = ctrl.update(DT, None, (0.2, 0.2))
        assert out.state is LegState.HOLDING
        np.testing.assert_array_equal(out.joints, tracked.joints)


def test_legs_stale_tilt_means_no_tilt() -> None:
    stale = settle(LegController(CFG), NEUTRAL, None).joints
    level = settle(LegController(CFG), NEUTRAL, (0.0, 0.0)).joints
    np.testing.assert_array_equal(stale, level)


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # inf * 0 on the way
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_legs_non_finite_targets_never_reach_a_servo(bad: float) -> None:
    ctrl = LegController(CFG)
    good = settle(ctrl, NEUTRAL, None).joints
    feet = NEUTRAL.copy()
    feet[2, 1] = bad
    out = ctrl.update(DT, feet, (0.0, 0.0))
    assert np.all(np.isfinite(out.joints))
    assert out.nonfinite[6:9].any() and not out.nonfinite[:6].any()
    np.testing.assert_array_equal(
        out.joints[6:9][out.nonfinite[6:9]], good[6:9][out.nonfinite[6:9]]
    )
    np.testing.assert_array_equal(out.joints[:6], good[:6])


# --- the core defends its own invariants (issue 9): dt, tilt, the final command -------------


def test_legs_negative_dt_does_not_jump_past_the_limits() -> None:
    """Defect 1: `period_s = -1` made `rate_limit` step by a negative amount, which np.clip
    turned into a jump: 8.45 rad published against limits of +-2.62."""
    ctrl = LegController(CFG)
    held = settle(ctrl, NEUTRAL, None).joints
    target = NEUTRAL + np.array([0.03, 0.0, 0.04])
    for _ in range(5):
        out = ctrl.update(-1.0, target, None)
        assert np.all((out.joints >= LO) & (out.joints <= HI))
        np.testing.assert_array_equal(out.joints, held)  # no time passed: no motion


@pytest.mark.parametrize("dt", [1e6, math.inf, math.nan])
def test_legs_huge_or_non_finite_dt_moves_at_most_two_periods(dt: float) -> None:
    ctrl = LegController(CFG)
    held = settle(ctrl, NEUTRAL, None).joints
    out = ctrl.update(dt, NEUTRAL + np.array([0.0, 0.0, 0.05]), None)
    step = math.radians(CFG.servo.max_speed_dps) * 2 * DT
    assert np.all(np.abs(out.joints - held) <= step + 1e-12)


def test_legs_clamp_tilt_commands_to_the_tilt_limit() -> None:
    """Defect 8: legs applied tilt commands unclamped."""
    limit = math.radians(CFG.tilt.max_deg)
    wild = settle(LegController(CFG), NEUTRAL, (1.2, -1.4))
    capped = settle(LegController(CFG), NEUTRAL, (limit, -limit))
    np.testing.assert_array_equal(wild.joints, capped.joints)
    assert wild.tilt_clamped and not capped.tilt_clamped
    assert clamp_tilt(CFG, math.nan, 0.1) == (0.0, 0.0, True)


def test_legs_final_command_is_clipped_to_the_limits_and_flagged() -> None:
    q = (LO + HI) / 2
    q[[0, 7]] = LO[0] - 0.5, HI[7] + 0.1
    out, clipped = clip_to_limits(MODEL, q)
    assert np.flatnonzero(clipped).tolist() == [0, 7]
    assert out[0] == LO[0] and out[7] == HI[7]


ANY = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=60, deadline=None)
@given(
    dt=ANY,
    shift=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
    tilt=st.none() | st.tuples(ANY, ANY),
)
def test_legs_any_input_gives_finite_joints_within_the_limits(dt, shift, tilt) -> None:
    ctrl = LegController(CFG)
    for _ in range(3):
        out = ctrl.update(dt, NEUTRAL + np.array(shift), tilt)
        assert np.all(np.isfinite(out.joints))
        assert np.all((out.joints >= LO) & (out.joints <= HI))
