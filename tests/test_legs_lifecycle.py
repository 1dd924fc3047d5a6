"""The legs' life cycle core (services/legs/lifecycle.py): transitions as plain data, the
arming ramp's speed, the stand-up and sit-down with the feet in place, the e-stop's hold;
when legs publish control/mode (`ModeBeat`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.legs.lifecycle import LifeCycle, smoothstep
from shared.config import RobotConfig
from shared.geometry import body_fk, joint_limits, neutral_feet
from shared.lifecycle import ModeBeat
from shared.lifecycle import OperatorAction as A
from shared.lifecycle import RobotState as S
from shared.messages import RobotMode

CFG = RobotConfig()
DT = CFG.control_period_s
LO, HI = joint_limits(CFG)

# (start state, action) -> state after it, before any tick
TRANSITIONS = [
    (S.DISARMED, A.ARM, S.ARMING),
    (S.DISARMED, A.DISARM, S.DISARMED),
    (S.DISARMED, A.ESTOP, S.DISARMED),
    (S.DISARMED, A.STOP, S.DISARMED),
    (S.READY, A.ARM, S.READY),
    (S.READY, A.ESTOP, S.ESTOP),
    (S.READY, A.DISARM, S.READY),  # sits once the planner stands (`follow`)
    (S.READY, A.WALK, S.READY),
    (S.ESTOP, A.ARM, S.ARMING),
    (S.ESTOP, A.DISARM, S.DISARMED),  # released in place: nothing moves after an e-stop
    (S.ESTOP, A.STOP, S.ESTOP),
    (S.ARMING, A.DISARM, S.SITTING),
    (S.ARMING, A.ESTOP, S.ESTOP),
    (S.STANDING_UP, A.DISARM, S.SITTING),
    (S.SITTING, A.ARM, S.SITTING),
]


def in_state(state: S) -> LifeCycle:
    """A life cycle brought to `state` the way an operator would."""
    life = LifeCycle(CFG, S.READY if state in (S.READY, S.ESTOP) else S.DISARMED)
    if state is S.ESTOP:
        life.request(A.ESTOP)
    if state in (S.ARMING, S.STANDING_UP, S.SITTING):
        life.request(A.ARM, life.stance)  # from the stance: a long ramp
    if state in (S.STANDING_UP, S.SITTING):
        run_until(life, lambda: life.state is S.STANDING_UP)
    if state is S.SITTING:
        life.request(A.DISARM)
    assert life.state is state
    return life


def run_until(life: LifeCycle, done, max_ticks: int = 5000) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    out = []
    for _ in range(max_ticks):
        if done():
            return out
        out.append(life.move(DT).copy())
    raise AssertionError(f"still {life.state} after {max_ticks} ticks")


@pytest.mark.parametrize(("start", "action", "after"), TRANSITIONS)
def test_transitions(start: S, action: A, after: S) -> None:
    life = in_state(start)
    life.request(action)
    assert life.state is after


def test_arm_ramps_at_the_arm_speed_then_stands_up_with_the_feet_in_place() -> None:
    life = LifeCycle(CFG, S.DISARMED)
    start = np.clip(np.zeros(18), LO, HI)  # legs straight out: far from seated
    life.request(A.ARM, start)
    qs = [start, *run_until(life, lambda: life.state is S.READY)]
    speeds = np.abs(np.diff(qs, axis=0)) / DT
    arming = speeds[: next(i for i, q in enumerate(qs) if np.allclose(q, life.seated)) or 1]
    assert arming.max() <= math.radians(CFG.lifecycle.arm_speed_dps) + 1e-9
    assert speeds.max() <= math.radians(CFG.servo.max_speed_dps)
    np.testing.assert_allclose(qs[-1], life.stance, atol=1e-9)
    feet = np.array([body_fk(CFG, q) for q in qs[len(arming) :]])
    assert np.abs(feet[:, :, :2] - neutral_feet(CFG)[:, :2]).max() < 1e-6  # rose, feet in place
    assert np.all(np.diff(-feet[:, 0, 2]) >= -1e-12)  # the body only rises
    assert all(np.all((q >= LO - 1e-12) & (q <= HI + 1e-12)) for q in qs)


def test_disarm_waits_for_the_planner_to_stand_then_sits_and_releases() -> None:
    life = LifeCycle(CFG, S.READY)
    life.request(A.DISARM)
    feet = neutral_feet(CFG)
    assert life.follow(life.stance, feet, standing=False) is not None and life.tracking
    life.follow(life.stance, feet, standing=True)
    assert life.state is S.SITTING
    qs = run_until(life, lambda: life.state is S.DISARMED)
    assert len(qs) == pytest.approx(CFG.lifecycle.stand_up_s / DT, abs=1)
    np.testing.assert_allclose(
        body_fk(CFG, qs[-1]), neutral_feet(CFG, CFG.lifecycle.seat_height_m), atol=1e-6
    )
    assert not life.state.torque


def test_estop_holds_every_joint_until_armed() -> None:
    life = in_state(S.STANDING_UP)
    for _ in range(10):
        life.move(DT)
    held = life.q.copy()
    life.request(A.ESTOP)
    assert all(np.array_equal(life.move(DT), held) for _ in range(100)) and life.estop
    life.request(A.STOP)
    life.request(A.WALK)
    assert life.state is S.ESTOP
    life.request(A.ARM)
    assert life.state is S.ARMING and not life.estop


def test_on_hardware_the_robot_powers_up_disarmed_until_an_operator_acts() -> None:
    life = LifeCycle(CFG, S.READY)  # a config's power_up: ready
    life.on_hardware()
    assert life.state is S.DISARMED and not life.state.torque
    life.request(A.ARM)
    life.on_hardware()
    assert life.state is S.ARMING


def test_a_measured_pose_with_nan_is_not_taken() -> None:
    life = LifeCycle(CFG, S.DISARMED)
    life.request(A.ARM, np.full(18, np.nan))
    assert np.all(np.isfinite(life.move(DT)))


def test_smoothstep() -> None:
    assert [smoothstep(u) for u in (-1.0, 0.0, 0.5, 1.0, 2.0)] == [0.0, 0.0, 0.5, 1.0, 1.0]


def _mode(stamp: float, state: S = S.READY, estop: bool = False) -> RobotMode:
    return RobotMode(stamp=stamp, tick=0, state=state.value, torque=state.torque, estop=estop)


# (stamp s, state, estop) per tick at 50 Hz with a 0.05 s period -> published?
BEATS = [
    ((0.00, S.READY, False), True),  # the first
    ((0.02, S.READY, False), False),
    ((0.04, S.READY, False), False),
    ((0.06, S.READY, False), True),  # a period since the last
    ((0.08, S.ESTOP, True), True),  # a change: at once
    ((0.10, S.ESTOP, True), False),
    ((0.12, S.DISARMED, False), True),
    ((0.02, S.DISARMED, False), True),  # bus time went back (a restarted sim): at once
]


def test_mode_is_published_on_a_change_at_once_else_every_period() -> None:
    beat = ModeBeat(0.05)
    assert [beat.due(_mode(*tick)) for tick, _ in BEATS] == [due for _, due in BEATS]


def test_a_zero_mode_period_publishes_every_tick() -> None:
    beat = ModeBeat(0.0)
    assert all(beat.due(_mode(k * DT)) for k in range(10))
