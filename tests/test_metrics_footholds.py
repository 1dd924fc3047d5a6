"""The foothold figures of the run summary (hexapod.metrics) on synthetic logs: each predicted
foothold is paired with the landing of its own swing, measured at the foot tip (FK of the
measured joints with the true body pose), and the terrain height error."""

from __future__ import annotations

import numpy as np
import pytest

from hexapod.metrics import _footholds
from hexapod.runlog import RunLog, footings, landings
from shared import messages as m
from shared.config import RobotConfig
from shared.geometry import body_ik, body_to_world, neutral_feet

CFG = RobotConfig()
DT = CFG.control_period_s
BODY = np.array([1.0, 2.0, 0.1])
RPY = np.array([0.0, 0.0, np.pi / 2])
FEET = neutral_feet(CFG)
TIPS = body_to_world(BODY, RPY, FEET)  # where the measured joints put the tips


def log_of(requests: list[tuple[float, int]], touchdowns: list[tuple[float, int]]) -> RunLog:
    """Requests (stamp, step) of leg 1 predicted at its true tip + 3 mm in x, touchdowns
    (stamp, leg) reporting the sphere centre 4 mm off the tip; the body stands at BODY.
    Stamps are ticks times DT, bit for bit as the sim stamps them."""
    log = RunLog()
    joints, _ = body_ik(CFG, FEET)
    for k in range(200):
        t = k * DT
        log.by_key["sensors/joints"].append(
            m.JointState(stamp=t, position=joints, velocity=np.zeros(18), effort=np.zeros(18))
        )
        log.by_key["truth/state"].append(
            m.TruthState(
                stamp=t,
                tick=k,
                position=BODY,
                rpy=RPY,
                feet=TIPS - [0.004, 0.0, 0.0],
                contact=np.ones(6, bool),
                force=np.zeros(6),
                body_ground_contact=False,
            )
        )
    for stamp, step in requests:
        log.by_key["control/footholds"].append(
            m.Footholds(
                stamp=stamp,
                step_index=step,
                legs=np.array([1]),
                world_xy=TIPS[None, 0, :2] + [0.003, 0.0],
                support_legs=np.array([2]),
                support_world=np.zeros((1, 3)),
                support_body=np.zeros((1, 3)),
                body_pose=np.zeros(4),
            )
        )
        log.by_key["height/reply"].append(
            m.HeightReply(
                stamp=stamp,
                step_index=step,
                legs=np.array([1]),
                height=np.array([0.052]),
                valid=np.array([step != 5]),
                snapshot=np.zeros(1, np.int64),
                snapshot_age_s=np.zeros(1),
            )
        )
    for stamp, leg in touchdowns:
        log.by_key["truth/touchdown"].append(
            m.TruthTouchdown(
                stamp=round(stamp / DT) * DT,
                leg=leg,
                position=TIPS[leg - 1] - [0.004, 0.0, 0.0],
                terrain_height=0.05,
            )
        )
    return log


def test_each_swing_takes_the_landing_of_its_own_leg_within_it() -> None:
    # swing 1: a scuff at lift-off, then the landing; swing 3: none (not the next one's);
    # swing 5: its own; swing 7: the run ends before it comes down (not a missing touchdown)
    log = log_of(
        [(0.2, 1), (1.2, 3), (2.2, 5), (3.2, 7)],
        [(0.3, 1), (0.5, 4), (1.0, 1), (2.9, 1)],
    )
    landed, missed = landings(log, CFG)
    assert [(x.step_index, round(x.touchdown.stamp, 9)) for x in landed] == [(1, 1.0), (5, 2.9)]
    assert missed == 1
    for x in landed:
        assert x.tip == pytest.approx(TIPS[0], abs=1e-9)  # FK, not the sphere centre


def test_errors_are_measured_at_the_tip_and_unknown_heights_counted() -> None:
    log = log_of([(0.2, 1), (1.2, 5)], [(0.9, 1), (1.9, 1)])
    out = _footholds(log, CFG)
    assert out["foothold_error_mm"] == {"rms": 3.0, "max": 3.0, "n": 2}
    assert out["terrain_height_error_mm"] == {"rms": 2.0, "max": 2.0, "n": 1}
    assert out["unknown_heights"] == 1  # step 5's reply was not valid
    assert out["swings_without_touchdown"] == 0


def feet_at(k: int, swing: list[int], step: int, footing: list[int], state: str) -> m.FootTargets:
    mask = np.zeros(6, bool)
    mask[np.array(swing, int) - 1] = True
    return m.FootTargets(
        stamp=k * DT,
        tick=k,
        feet=FEET,
        swing=mask,
        body_pose=np.zeros(4),
        phase=0.0,
        step_frequency_hz=0.5,
        step_index=step,
        state=state,
        footing=np.array(footing, np.uint8),
    )


def test_landings_are_classified_from_the_planner_s_foot_targets_alone() -> None:
    """No truth: tripod A lands (1 measured, 3 flat, 5 blind), B lands measured in the tick a
    hold begins, a step tried again from the hold is held again (its request at that tick),
    and one held after its swing went out (off lockstep) is no landing."""
    a, b, none = [1, 3, 5], [2, 4, 6], []
    log = RunLog()
    for k, args in enumerate(
        [
            (a, 1, [0, 1, 1, 1, 2, 1], "walking"),
            (b, 2, [0, 0, 1, 0, 2, 0], "walking"),  # A landed as it said; B swings
            (none, 2, [0, 0, 1, 0, 2, 0], "holding"),  # B landed; step 3 held at once
            (none, 2, [0, 0, 1, 0, 2, 0], "holding"),  # still held: no new hold
            (none, 2, [0, 0, 1, 0, 2, 0], "holding"),  # tried again (request) and held
            (none, 2, [0, 0, 1, 0, 2, 0], "standing"),
            (a, 3, [0, 0, 1, 0, 2, 0], "walking"),
            (none, 2, [0, 0, 1, 0, 2, 0], "holding"),  # held after it went out: put back down
        ]
    ):
        log.by_key["control/feet"].append(feet_at(k, *args))
    log.by_key["control/footholds"].append(
        m.Footholds(
            stamp=4 * DT,
            step_index=3,
            legs=np.array(a),
            world_xy=np.zeros((3, 2)),
            support_legs=np.array(b),
            support_world=np.zeros((3, 3)),
            support_body=np.zeros((3, 3)),
            body_pose=np.zeros(4),
        )
    )
    out = footings(log)
    assert out.landed == {
        (1, 1): "measured",
        (1, 3): "flat",
        (1, 5): "blind",
        (2, 2): "measured",
        (2, 4): "measured",
        (2, 6): "measured",
    }
    assert out.counts == {"measured": 4, "flat": 1, "blind": 1}
    assert out.holds == 3
