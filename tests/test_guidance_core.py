"""Guidance controller core (sec. 3.3): track geometry, course, waypoint switching, speed,
first-track rule, stale LPS, script mode, missions."""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.guidance.core import (
    AT_WAYPOINT_M,
    Guidance,
    GuidanceState,
    InPlaceTurn,
    PositionFilter,
    StepEnds,
    TrackErrors,
    Turning,
    approach_speed,
    cone_yaw,
    course_command,
    fix_xy,
    mission_tracks,
    track_errors,
    walk_command,
)
from services.guidance.cover import covered_crab
from services.guidance.node import scenario_arg
from shared.config import RobotConfig
from shared.geometry import neutral_feet
from shared.messages import FootTargets, GuidanceProgress, Imu, LpsFix, MotionCommand
from shared.scenario import parse

CFG = RobotConfig()
GAINS = CFG.guidance
UNFILTERED = dataclasses.replace(GAINS, lps_filter_tau_s=0.0)
MAX_YAW_RATE = math.radians(CFG.gait.max_yaw_rate_dps)
MAX_GAP = CFG.timing.max_age_lps_s
DT = CFG.control_period_s
COVERED = covered_crab(neutral_feet(CFG), CFG.gait.step_size_m, CFG.camera)
TURN = Turning.of(CFG)
TOLERANCE = math.radians(GAINS.heading_tolerance_deg)
STOP = GAINS.cruise_speed_mps**2 / (2 * CFG.gait.accel_mps2)  # m, stopping to turn in place
XY = np.array


def guidance(gains=UNFILTERED, script=None) -> Guidance:
    return Guidance(
        gains, MAX_GAP, script, turn=dataclasses.replace(TURN, k_heading=gains.k_heading)
    )


def mission(*waypoints, gains=UNFILTERED) -> Guidance:
    g = guidance(gains)
    g.set_mission(np.array(waypoints, dtype=float))
    return g


def tick(g: Guidance, t: float, xy, yaw) -> tuple[MotionCommand, GuidanceProgress]:
    """One update at `t` with a valid fix at `xy` (None: no fresh fix) and the IMU `yaw`
    (None: stale); the messages of that tick, the track left out."""
    fix = None if xy is None else LpsFix(stamp=t, position=np.append(xy, 0.1), valid=True)
    imu = None
    if yaw is not None:
        imu = Imu(stamp=t, roll=0.0, pitch=0.0, yaw=yaw, gyro=np.zeros(3), accel=np.zeros(3))
    motion, progress, _ = g.update(t, fix, imu)
    assert motion.stamp == progress.stamp == t
    return motion, progress


TRACKING, DONE = GuidanceState.TRACKING.value, GuidanceState.DONE.value
TURNING = GuidanceState.TURNING.value
STALE, IDLE, SCRIPT = (
    GuidanceState.STALE_STOP.value,
    GuidanceState.IDLE.value,
    GuidanceState.SCRIPT.value,
)


# --- track geometry --------------------------------------------------------------------------

# (source, dest, position, in_track, cross_track)
TRACK_CASES = [
    ((0, 0), (2, 0), (1.0, 0.3), 1.0, 0.3),  # left of an eastward track
    ((0, 0), (2, 0), (1.0, -0.3), 1.0, -0.3),  # right of it
    ((0, 0), (0, 2), (-0.2, 0.5), 0.5, 0.2),  # northward track: west is left
    ((0, 0), (0, 2), (0.2, 0.5), 0.5, -0.2),
    ((1, 1), (-1, 1), (0.0, 0.5), 1.0, 0.5),  # westward track: south is left
    ((0, 0), (1, 1), (0.0, 1.0), math.sqrt(0.5), math.sqrt(0.5)),
    ((0, 0), (1, 1), (1.0, 0.0), math.sqrt(0.5), -math.sqrt(0.5)),
    ((0, 0), (2, 0), (-0.5, 0.0), -0.5, 0.0),  # behind the source
    ((0, 0), (2, 0), (2.5, -0.1), 2.5, -0.1),  # past the destination
]


@pytest.mark.parametrize(("a", "b", "p", "in_track", "cross"), TRACK_CASES)
def test_guidance_in_track_and_signed_cross_track(a, b, p, in_track, cross) -> None:
    e = track_errors(XY(a, float), XY(b, float), XY(p))
    assert e.in_track == pytest.approx(in_track)
    assert e.cross_track == pytest.approx(cross)
    assert e.length == pytest.approx(math.dist(a, b))


@given(
    st.floats(-math.pi, math.pi),
    st.floats(0.1, 5.0),
    st.floats(-3.0, 3.0),
    st.floats(-2.0, 2.0),
)
def test_guidance_track_errors_recompose_the_position(heading, length, along, across) -> None:
    a = XY([0.3, -0.7])
    u, left = (
        XY([math.cos(heading), math.sin(heading)]),
        XY([-math.sin(heading), math.cos(heading)]),
    )
    e = track_errors(a, a + length * u, a + along * u + across * left)
    assert e.in_track == pytest.approx(along, abs=1e-9)
    assert e.cross_track == pytest.approx(across, abs=1e-9)
    assert math.cos(e.heading - heading) == pytest.approx(1.0)


@pytest.mark.parametrize("cross", [0.05, -0.05, 0.5, -0.5, 3.0, -3.0])
def test_guidance_course_steers_towards_the_track_and_saturates(cross: float) -> None:
    heading = 0.4
    course = course_command(TrackErrors(1.0, cross, 2.0, heading), GAINS)
    correction = heading - course
    assert math.copysign(1.0, correction) == math.copysign(1.0, cross)  # left -> steer right
    limit = math.radians(GAINS.max_intercept_deg)
    assert abs(correction) == pytest.approx(min(GAINS.k_cross_track * abs(cross), limit))
    # dy/dt = V sin(course - track) has the opposite sign of y: the error shrinks.
    assert math.sin(course - heading) * cross < 0


@given(
    st.floats(-math.pi, math.pi),
    st.floats(0.005, 2.0),
    st.sampled_from([1.0, -1.0]),
    st.floats(-1.0, 3.0),
)
def test_guidance_course_closes_the_cross_track_on_either_side_of_any_track(
    heading: float, offset: float, side: float, along: float
) -> None:
    """Left (+) or right (-) of a track in any direction: the cross-track has that sign, and
    the course leads back towards the track while still going along it."""
    a = XY([0.5, -0.2])
    u = XY([math.cos(heading), math.sin(heading)])
    left = XY([-u[1], u[0]])
    e = track_errors(a, a + 2.0 * u, a + along * u + side * offset * left)
    assert math.copysign(1.0, e.cross_track) == side
    course = course_command(e, GAINS)
    velocity = XY([math.cos(course), math.sin(course)])
    assert velocity @ left * side < 0  # back towards the track
    assert velocity @ u > 0  # and along it: the intercept angle stays below 90 deg


# --- closed loop: a kinematic robot walking the commanded course ----------------------------


def walk(g: Guidance, start, yaw: float, ticks: int, dt: float = DT, k0: int = 0):
    """The robot walks at the commanded speed in direction yaw + crab and turns at the
    commanded yaw rate; returns the (command, progress) pairs and final position and yaw."""
    pos, outs = XY(start, float), []
    for k in range(k0, k0 + ticks):
        cmd, progress = tick(g, k * dt, pos.copy(), yaw)
        outs.append((cmd, progress))
        heading = yaw + cmd.crab
        pos = pos + cmd.speed * dt * XY([math.cos(heading), math.sin(heading)])
        yaw = yaw + cmd.yaw_rate * dt
    return outs, pos, yaw


@pytest.mark.parametrize("walk_mode", ["crab", "turn"])
@pytest.mark.parametrize("start", [(0.3, 0.4), (0.3, -0.4)])
def test_guidance_converges_onto_the_track_from_either_side(walk_mode, start) -> None:
    gains = dataclasses.replace(UNFILTERED, walk_mode=walk_mode)
    g = mission((0.0, 0.0), (4.0, 0.0), gains=gains)
    tick(g, 0.0, XY([0.0, 0.0]), 0.3)  # the mission starts at waypoint 1
    outs, pos, yaw = walk(g, start, yaw=0.3, ticks=int(60 / DT), k0=1)  # pushed off the track
    cross = np.array([p.cross_track_m for _, p in outs if p.state == TRACKING])
    assert abs(cross[0]) == pytest.approx(0.4, abs=0.01)
    assert np.all(np.abs(cross) <= 0.4 + 1e-9)  # never worse than at the start
    assert np.all(np.abs(cross[len(cross) // 2 :]) < 0.02)
    assert outs[-1][1].state == DONE and outs[-1][1].done and outs[-1][0].speed == 0.0
    assert pos[0] >= 4.0 and abs(pos[1]) < 0.02
    if walk_mode == "crab":  # held at its value at mission start, brought into the cone
        assert yaw == pytest.approx(min(0.3, TURN.aim), abs=1e-3)
    else:
        assert math.cos(yaw) == pytest.approx(1.0, abs=1e-3)  # faces the track


@pytest.mark.parametrize("walk_mode", ["crab", "turn"])
def test_guidance_switches_waypoints_and_stops_at_the_last(walk_mode: str) -> None:
    gains = dataclasses.replace(UNFILTERED, walk_mode=walk_mode)
    g = mission((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), gains=gains)
    outs, pos, _ = walk(g, (0.0, 0.0), yaw=0.0, ticks=int(80 / DT))
    legs = [p.leg_index for _, p in outs]
    assert legs[0] == 1 and sorted(set(legs)) == [1, 2, 3]
    assert legs == sorted(legs)  # waypoints in order, never back
    reached = [p.waypoints_reached for _, p in outs]
    assert reached[0] == 1 and reached[-1] == 4 and reached == sorted(reached)
    assert all(p.waypoints_total == 4 for _, p in outs)
    done = [c for c, p in outs if p.state == DONE]
    assert done and all(c.speed == 0.0 and c.crab == 0.0 and c.yaw_rate == 0.0 for c in done)
    assert math.dist(pos, (0.0, 1.0)) < 0.05


def test_guidance_switches_when_in_track_reaches_the_track_length() -> None:
    g = mission((0.0, 0.0), (1.0, 0.0), (1.0, 1.0))
    assert tick(g, 0.0, XY([0.0, 0.0]), 0.0)[1].leg_index == 1
    near = 1.0 - STOP - 0.001  # short of the switch: walking on to turn in place, it stops
    _, before = tick(g, 0.1, XY([near, 0.3]), 0.0)
    assert before.leg_index == 1 and before.in_track_m == pytest.approx(near)
    _, after = tick(g, 0.2, XY([1.0, 0.3]), 0.0)  # in-track = length, well off the point
    assert after.leg_index == 2 and after.waypoints_reached == 2
    assert after.in_track_m == pytest.approx(0.3) and after.cross_track_m == pytest.approx(0.0)
    stop, last = tick(g, 0.3, XY([0.5, 1.2]), 0.0)  # past the last one at once
    assert last.state == DONE and stop.speed == 0.0


def test_guidance_switches_when_the_robot_not_its_filtered_fix_reaches_the_waypoint() -> None:
    # With the LPS low-pass on, the filtered position trails the robot by about v tau; the
    # switch allows for it, so the robot turns at the waypoint instead of overshooting it.
    g = mission((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), gains=GAINS)
    outs, _, _ = walk(g, (0.0, 0.0), yaw=0.0, ticks=int(60 / DT))
    switch = next(k for k, (_, p) in enumerate(outs) if p.leg_index == 2)
    pos = XY([0.0, 0.0])
    for c, _ in outs[:switch]:  # the true position at the switch (walk's model, replayed)
        pos = pos + c.speed * DT * XY([math.cos(c.crab), math.sin(c.crab)])
    lag = GAINS.cruise_speed_mps * GAINS.lps_filter_tau_s
    assert lag > 0.02  # what the switch would be late by, without the allowance
    assert abs(pos[0] + STOP - 2.0) < 0.1 * lag  # and stops there to turn in place


# (remaining along the last track m, expected speed m/s)
SPEED_CASES = [
    (5.0, GAINS.cruise_speed_mps),
    (GAINS.slow_radius_m, GAINS.cruise_speed_mps),
    (GAINS.slow_radius_m / 2, max(GAINS.min_speed_mps, GAINS.cruise_speed_mps / 2)),
    (GAINS.slow_radius_m * 0.4, max(GAINS.min_speed_mps, GAINS.cruise_speed_mps * 0.4)),
    (0.001, GAINS.min_speed_mps),
    (-0.1, GAINS.min_speed_mps),
]


@pytest.mark.parametrize(("remaining", "speed"), SPEED_CASES)
def test_guidance_slows_down_linearly_near_the_last_waypoint(remaining, speed) -> None:
    assert approach_speed(remaining, GAINS) == pytest.approx(speed)


def test_guidance_slows_only_on_the_last_track() -> None:
    g = mission((0.0, 0.0), (1.0, 0.0), (1.0, 1.0))
    tick(g, 0.0, XY([0.0, 0.0]), 0.0)
    near_first, first = tick(g, 0.05, XY([0.95, 0.0]), 0.0)
    assert first.leg_index == 1 and near_first.speed == GAINS.cruise_speed_mps
    near_last, last = tick(g, 0.1, XY([1.0, 0.9]), math.pi / 2)  # facing the second track
    assert last.leg_index == 2 and last.state == TRACKING
    assert near_last.speed == pytest.approx(GAINS.cruise_speed_mps * 0.1 / GAINS.slow_radius_m)


def test_guidance_walk_command_modes() -> None:
    # crab: yaw held at 0.2 while walking at 0.25 (within the camera's cone); turn (the
    # default): turn to face the course.
    crab_gains = dataclasses.replace(GAINS, walk_mode="crab")
    assert GAINS.walk_mode == "turn"
    crab, rate, error = walk_command(0.25, 0.3, 0.2, crab_gains, TURN)
    assert crab == pytest.approx(-0.05)
    assert rate == pytest.approx(GAINS.k_heading * -0.1) and error == pytest.approx(-0.1)
    crab, rate, error = walk_command(math.pi / 2, 0.25, 0.2, GAINS, TURN)
    assert crab == pytest.approx(math.pi / 2 - 0.25) == error
    assert rate == pytest.approx(MAX_YAW_RATE)  # k_heading * 1.32 rad, clipped
    crab, rate, _ = walk_command(-3.0, 3.0, 0.0, GAINS, TURN)
    assert crab == pytest.approx(2 * math.pi - 6.0)  # wrapped: the short way round
    assert rate > 0


def test_guidance_crab_mode_holds_the_yaw_only_within_the_cameras_cone() -> None:
    # Walking north with the yaw held east: the body turns to the cone's edge (aim), the
    # nearest yaw to the held one from which the camera sees every foothold.
    crab_gains = dataclasses.replace(GAINS, walk_mode="crab")
    _, rate, error = walk_command(math.pi / 2, 0.0, 0.0, crab_gains, TURN)
    assert error == pytest.approx(math.pi / 2 - TURN.aim) and rate > 0
    assert cone_yaw(math.pi / 2, 0.0, TURN.aim) == pytest.approx(math.pi / 2 - TURN.aim)
    assert cone_yaw(TURN.aim / 2, 0.0, TURN.aim) == 0.0  # within the cone: the yaw as wanted
    assert cone_yaw(math.pi, -math.pi + 0.01, 0.0) == pytest.approx(math.pi)  # wrapped


@pytest.mark.parametrize("walk_mode", ["crab", "turn"])
def test_guidance_turns_in_place_onto_a_track_then_walks(walk_mode: str) -> None:
    # The second track turns by 90 deg: stop, turn in place to within the tolerance, walk on.
    gains = dataclasses.replace(UNFILTERED, walk_mode=walk_mode)
    g = mission((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), gains=gains)
    outs, pos, _ = walk(g, (0.0, 0.0), yaw=0.0, ticks=int(40 / DT))
    turning = [(c, p) for c, p in outs if p.state == TURNING]
    assert turning and all(c.speed == 0.0 and c.yaw_rate > 0 for c, _ in turning)
    assert {p.leg_index for _, p in turning} == {2}  # at the corner only
    after = next(k for k, (_, p) in enumerate(outs) if p.leg_index == 2 and p.state == TRACKING)
    assert outs[after][0].speed > 0
    walking = [c for c, p in outs if p.state == TRACKING]
    assert max(abs(c.crab) for c in walking) <= COVERED  # never walks beyond the cover
    assert outs[-1][1].state == DONE and math.dist(pos, (1.0, 1.0)) < 0.05


def test_guidance_in_place_turn_starts_beyond_its_angle_and_ends_within_tolerance() -> None:
    small = math.radians(GAINS.turn_in_place_deg) * 0.9
    assert InPlaceTurn(TURN).update(small, small, True) is None  # a small error: walk on
    assert InPlaceTurn(TURN).update(1.1 * TURN.in_place, 0.0, False) is not None  # beyond it
    off = 0.75 * TURN.in_place  # beyond the tolerance
    beyond = InPlaceTurn(TURN).update(off, 1.1 * COVERED, False)  # a crab beyond the cover
    assert beyond == TURN.step_rate(off)
    turn = InPlaceTurn(TURN)
    first = turn.update(2 * TURN.step_turn, 0.0, False)
    assert first == TURN.max_yaw_rate  # a full step's turn at the fastest rate
    assert turn.update(small, small, False) == first  # held through the step
    assert turn.update(small, small, True) == pytest.approx(2 * TURN.min_frequency * small)
    assert turn.update(0.9 * TOLERANCE, 0.0, False) is not None  # ends only at a step's end
    assert turn.update(0.9 * TOLERANCE, 0.0, True) is None


def test_guidance_in_place_step_rate_turns_the_rest_in_one_step() -> None:
    # eq. 1 for the farthest foot: a step at the fastest rate turns S_s / R, a smaller rest is
    # turned in one step at f_min (it lasts 1 / (2 f_min))
    radius = float(np.max(np.hypot(*neutral_feet(CFG)[:, :2].T)))
    assert TURN.step_turn == pytest.approx(CFG.gait.step_size_m / radius)
    rest = 0.5 * TURN.step_turn
    rate = TURN.step_rate(-rest)
    assert abs(rate) * radius / (2 * CFG.gait.step_size_m) < TURN.min_frequency  # f_min step
    assert rate / (2 * TURN.min_frequency) == pytest.approx(-rest)
    assert TURN.step_rate(-1.5 * TURN.step_turn) == -TURN.max_yaw_rate


def test_guidance_a_step_end_is_said_once_per_step() -> None:
    def feet(phase: float, f: float, index: int = 1, state: str = "walking") -> FootTargets:
        return FootTargets(
            stamp=0.0, tick=0, feet=np.zeros((6, 3)), swing=np.zeros(6, bool),
            body_pose=np.zeros(4), phase=phase, step_frequency_hz=f, step_index=index,
            state=state, footing=np.zeros(6, np.uint8),
        )  # fmt: skip

    ends = StepEnds(0.021)
    assert ends.update(None) and ends.update(feet(0.2, 0.0, state="standing"))
    # 0.5 Hz: a step lasts 1 s; at phase 0.49 (step progress 0.98) 0.02 s are left
    assert not ends.update(feet(0.47, 0.5))
    assert ends.update(feet(0.49, 0.5)) and not ends.update(feet(0.495, 0.5))  # once
    assert not ends.update(feet(0.7, 0.5, 2)) and ends.update(feet(0.995, 0.5, 2))
    assert not StepEnds(0.019).update(feet(0.49, 0.5))


@pytest.mark.parametrize("final", [math.pi / 2, -2.5])
def test_guidance_turns_to_the_final_heading_at_the_last_waypoint(final: float) -> None:
    g = guidance()
    g.set_mission(XY([[1.0, 0.0]]), final)
    outs, pos, yaw = walk(g, (0.0, 0.0), yaw=0.0, ticks=int(30 / DT))
    states = [p.state for _, p in outs]
    assert states[-1] == DONE and "turning" in states
    last = states.index("turning", states.index("tracking"))  # the turn after the track
    assert all(c.speed == 0.0 for c, _ in outs[last:])
    assert all(p.waypoints_reached == 1 and not p.done for _, p in outs[last:] if p.state != DONE)
    # the planner settles on six feet once the heading is reached, not before
    assert all(c.settle == (p.state == DONE) for c, p in outs[last:])
    assert abs(math.remainder(yaw - final, 2 * math.pi)) <= TOLERANCE
    assert math.dist(pos, (1.0, 0.0)) < 0.05


@pytest.mark.parametrize("crab_deg", [30.0, 60.0, 90.0, -120.0])
def test_guidance_script_crab_beyond_the_cover_turns_the_body_keeping_the_direction(
    crab_deg: float,
) -> None:
    script = scenario(
        commands=[{"t_s": 0.0, "speed_mps": 0.1, "crab_deg": crab_deg, "yaw_rate_dps": 0.0}]
    )
    g = guidance(script=script)
    outs, pos, yaw = walk(g, (0.0, 0.0), yaw=0.2, ticks=int(20 / DT))
    direction = 0.2 + math.radians(crab_deg)
    assert g.crab_guard.turns == 1
    assert outs[0][0].speed == 0.0  # turns in place first: no step beyond the cover
    assert all(abs(c.crab) <= COVERED for c, _ in outs if c.speed > 0)
    assert math.remainder(yaw + math.copysign(TURN.aim, crab_deg) - direction, 2 * math.pi) == (
        pytest.approx(0.0, abs=TOLERANCE)
    )
    travel = math.atan2(pos[1], pos[0])
    assert math.remainder(travel - direction, 2 * math.pi) == pytest.approx(0.0, abs=0.02)
    assert all(p.state == SCRIPT for _, p in outs)


def test_guidance_script_crab_within_the_cover_passes_as_it_is() -> None:
    crab = 0.9 * COVERED
    script = scenario(commands=[{"t_s": 0.0, "speed_mps": 0.1, "crab_deg": math.degrees(crab)}])
    g = guidance(script=script)
    cmd, _ = tick(g, 0.0, None, 0.3)
    assert (cmd.speed, cmd.crab, cmd.yaw_rate) == pytest.approx((0.1, crab, 0.0))
    assert g.crab_guard.turns == 0


# --- first track, stale LPS, missions, script ------------------------------------------------


def test_guidance_first_track_starts_at_the_robot() -> None:
    g = mission((2.0, 1.0), (4.0, 1.0))
    cmd, out = tick(g, 0.0, XY([0.0, 0.0]), math.atan2(1.0, 2.0))  # facing waypoint 1
    assert out.state == TRACKING and out.leg_index == 0
    assert out.waypoints_reached == 0 and out.cross_track_m == pytest.approx(0.0)
    assert cmd.crab == pytest.approx(0.0, abs=1e-12) and cmd.speed > 0  # at waypoint 1


def test_guidance_first_waypoint_at_the_robot_counts_as_reached() -> None:
    g = mission((0.02, -0.01), (2.0, 0.0))
    _, out = tick(g, 0.0, XY([0.0, 0.0]), 0.0)
    assert out.leg_index == 1 and out.waypoints_reached == 1
    # The first track is waypoint 1 -> waypoint 2; the robot is just left of it and behind.
    assert out.cross_track_m == pytest.approx(0.01, abs=1e-3)
    assert out.in_track_m == pytest.approx(-0.02, abs=1e-3)


def test_guidance_mission_tracks_skip_zero_length_tracks() -> None:
    points, dest = mission_tracks(XY([0.0, 0.0]), XY([[1.0, 0.0], [1.0, 0.01], [2.0, 0.0]]))
    np.testing.assert_array_equal(points, [[0, 0], [1, 0], [2, 0]])
    assert dest.tolist() == [0, 2]
    points, dest = mission_tracks(XY([0.0, 0.0]), XY([[0.01, 0.0], [1.0, 0.0]]))
    np.testing.assert_array_equal(points, [[0.01, 0], [1, 0]])  # from waypoint 1, not the robot
    assert dest.tolist() == [1]
    points, dest = mission_tracks(XY([0.0, 0.0]), XY([[AT_WAYPOINT_M / 2, 0.0]]))
    assert len(points) == 1 and dest.size == 0


def test_guidance_mission_at_the_robot_is_done_at_once() -> None:
    _, out = tick(mission((0.0, 0.01)), 0.0, XY([0.0, 0.0]), 0.0)
    assert out.state == DONE and out.done and out.waypoints_reached == 1


def test_guidance_stale_lps_stops_and_resumes() -> None:
    g = mission((0.0, 0.0), (3.0, 0.0))
    assert tick(g, 0.0, None, 0.0)[1].state == STALE  # no fix yet
    moving, tracking = tick(g, 0.1, XY([0.0, 0.02]), 0.0)
    assert tracking.state == TRACKING and moving.speed > 0
    for t in (0.2, 0.3):
        for xy, yaw in ((None, 0.0), (XY([0.0, 0.02]), None)):
            cmd, out = tick(g, t, xy, yaw)
            assert out.state == STALE  # a halt, not the mission's end: the step resumes
            assert (cmd.speed, cmd.crab, cmd.yaw_rate, cmd.settle) == (0.0, 0.0, 0.0, False)
    back, resumed = tick(g, 0.4, XY([0.0, 0.02]), 0.0)
    assert resumed.state == TRACKING and back.speed == moving.speed
    assert resumed.leg_index == tracking.leg_index


def test_guidance_done_stays_done_without_sensors_or_when_pushed_off() -> None:
    g = mission((1.0, 0.0))
    tick(g, 0.0, XY([0.0, 0.0]), 0.0)
    cmd, out = tick(g, 0.1, XY([1.2, 0.0]), 0.0)
    assert out.state == DONE and cmd.settle  # the planner settles on six feet at once
    cmd, out = tick(g, 0.2, None, None)
    assert out.state == DONE and cmd.settle
    # pushed back behind the last waypoint: the mission is over, it does not walk back
    cmd, out = tick(g, 0.3, XY([0.5, 0.4]), 0.0)
    assert out.state == DONE and (cmd.speed, cmd.crab, cmd.yaw_rate) == (0, 0, 0) and cmd.settle
    assert out.waypoints_reached == out.waypoints_total == 1


def test_guidance_new_mission_replaces_the_old_one() -> None:
    g = mission((5.0, 0.0))
    assert tick(g, 0.0, XY([0.0, 0.0]), 0.0)[0].crab == pytest.approx(0.0)
    g.set_mission(XY([[0.0, 5.0], [0.0, 6.0]]))
    cmd, out = tick(g, 0.1, XY([1.0, 0.0]), 0.0)
    assert out.waypoints_total == 2 and out.leg_index == 0
    assert cmd.crab == pytest.approx(math.atan2(5.0, -1.0))  # from where the robot is now
    g.set_mission(np.zeros((0, 2)))  # an empty mission cancels
    cmd, out = tick(g, 0.2, XY([1.0, 0.0]), 0.0)
    assert out.state == IDLE and cmd.speed == 0.0


def scenario(**extra):
    return parse({"name": "t", "duration_s": 10, **extra})


CRAB_DEG = (0.5 * math.degrees(COVERED), -0.8 * math.degrees(COVERED))  # within the cover


def test_guidance_script_mode_publishes_the_timed_commands() -> None:
    # crab angles within the camera's cover (the rest: the crab guard's tests)
    script = scenario(
        commands=[
            {"t_s": 1.0, "speed_mps": 0.1, "crab_deg": CRAB_DEG[0], "yaw_rate_dps": 0.0},
            {"t_s": 3.0, "speed_mps": 0.05, "crab_deg": CRAB_DEG[1], "yaw_rate_dps": 10.0},
        ]
    )
    g = guidance(script=script)
    # (t, speed, crab rad, yaw rate rad/s); before the first command: stand
    for t, speed, crab, rate in [
        (0.5, 0.0, 0.0, 0.0),
        (1.0, 0.1, math.radians(CRAB_DEG[0]), 0.0),
        (2.9, 0.1, math.radians(CRAB_DEG[0]), 0.0),
        (3.0, 0.05, math.radians(CRAB_DEG[1]), math.radians(10)),
        (9.0, 0.05, math.radians(CRAB_DEG[1]), math.radians(10)),
    ]:
        cmd, out = tick(g, t, None, None)  # no sensors needed
        assert out.state == SCRIPT
        assert (cmd.speed, cmd.crab, cmd.yaw_rate) == pytest.approx((speed, crab, rate))


def test_guidance_without_script_or_mission_is_idle() -> None:
    cmd, out = tick(guidance(), 1.0, XY([0.0, 0.0]), 0.0)
    assert out.state == IDLE and (cmd.speed, cmd.crab, cmd.yaw_rate) == (0, 0, 0)
    assert not cmd.settle  # no mission ended: a halt
    assert out.waypoints_total == 0


def test_guidance_scenario_waypoints_are_the_first_mission() -> None:
    g = guidance(script=scenario(waypoints=[[1.0, 0.0], [1.0, 1.0]]))
    _, out = tick(g, 0.0, XY([0.0, 0.0]), 0.0)
    assert out.state == TRACKING and out.waypoints_total == 2


def test_guidance_returns_the_ground_track_once_at_each_mission_start() -> None:
    """guidance/mission: the track points (robot, then waypoints) on the tick a mission
    starts, never again, and again for a new mission."""
    g = mission((1.0, 0.0), (1.0, 1.0))
    imu = Imu(stamp=0.0, roll=0.0, pitch=0.0, yaw=0.0, gyro=np.zeros(3), accel=np.zeros(3))
    here = LpsFix(stamp=0.1, position=XY([0.2, 0.0, 0.1]), valid=True)
    assert g.update(0.0, None, imu)[2] is None  # not started: no fix yet
    track = g.update(0.1, here, imu)[2]
    assert track.stamp == 0.1
    np.testing.assert_array_equal(track.waypoints, [[0.2, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert g.update(0.2, dataclasses.replace(here, stamp=0.2), imu)[2] is None
    g.set_mission(XY([[0.0, 2.0]]))
    track = g.update(0.3, dataclasses.replace(here, stamp=0.3), imu)[2]
    np.testing.assert_array_equal(track.waypoints, [[0.2, 0.0], [0.0, 2.0]])


# --- LPS filter and node helpers -------------------------------------------------------------


def test_guidance_lps_filter_is_first_order_per_new_fix() -> None:
    f = PositionFilter(tau_s=0.3, max_gap_s=MAX_GAP)
    np.testing.assert_array_equal(f.update(0.0, XY([0.0, 0.0])), [0.0, 0.0])
    alpha = 1 - math.exp(-0.1 / 0.3)
    np.testing.assert_allclose(f.update(0.1, XY([1.0, 0.0])), [alpha, 0.0])
    np.testing.assert_allclose(f.update(0.1, XY([1.0, 0.0])), [alpha, 0.0])  # same fix again
    np.testing.assert_allclose(f.update(0.2, XY([1.0, 0.0])), [1 - (1 - alpha) ** 2, 0.0])
    # After a dropout longer than the LPS max age, start again at the fix.
    np.testing.assert_array_equal(f.update(0.2 + MAX_GAP + 0.1, XY([3.0, 2.0])), [3.0, 2.0])


def test_guidance_invalid_fix_counts_as_none() -> None:
    fix = LpsFix(stamp=1.0, position=XY([1.0, 2.0, 0.1]), valid=True)
    stamp, xy = fix_xy(fix)
    assert stamp == 1.0 and xy.tolist() == [1.0, 2.0]
    assert fix_xy(dataclasses.replace(fix, valid=False)) is None
    assert fix_xy(None) is None


def test_guidance_scenario_argument_loads_a_file_and_rejects_unknown_names(tmp_path) -> None:
    path = tmp_path / "wp.yaml"
    path.write_text("name: wp\nduration_s: 5\nwaypoints: [[1, 0], [2, 0]]\n")
    assert scenario_arg(str(path)).waypoints == [[1.0, 0.0], [2.0, 0.0]]
    with pytest.raises(argparse.ArgumentTypeError, match="no scenario"):
        scenario_arg("no-such-scenario")
