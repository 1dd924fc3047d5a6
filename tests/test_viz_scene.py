"""The viz scene: what each bus message draws, by message time alone (the same live and in
`hexapod export`)."""

from __future__ import annotations

import numpy as np
from recorder_support import depth, imu

from services.viz.scene import PLAN_REFRESH_S, Scene
from shared import messages as m
from shared.config import RobotConfig

CFG = RobotConfig()
PERIOD_S = 0.02  # s: the control period of the feeds below


def joints(stamp: float) -> m.JointState:
    return m.JointState(
        stamp=stamp, position=np.full(18, 0.1), velocity=np.zeros(18), effort=np.zeros(18)
    )


def feet(stamp: float) -> m.FootTargets:
    return m.FootTargets(
        stamp=stamp,
        tick=0,
        feet=np.zeros((6, 3)),
        swing=np.zeros(6, bool),
        body_pose=np.array([0.5, 0.0, 0.1, 0.0]),
        phase=0.0,
        step_frequency_hz=0.0,
        step_index=0,
        state="walking",
        footing=np.zeros(6, np.uint8),
    )


def footholds(stamp: float) -> m.Footholds:
    return m.Footholds(
        stamp=stamp,
        step_index=1,
        legs=np.array([1, 3, 5]),
        world_xy=np.array([[0.3, -0.2], [-0.1, -0.2], [0.1, 0.2]]),
        support_legs=np.array([2, 4, 6]),
        support_world=np.zeros((3, 3)),
        support_body=np.zeros((3, 3)),
        body_pose=np.zeros(4),
    )


def topics(out: list[tuple[str, object]]) -> list[str]:
    return [t for t, _ in out]


def test_each_joint_state_draws_the_robot_and_the_plan_each_second() -> None:
    scene = Scene(CFG)
    drawn = [topics(scene.feed("sensors/joints", joints(k * PERIOD_S))) for k in range(120)]
    assert all(t[:3] == ["transforms", "robot", "joints"] for t in drawn)
    plans = [k for k, t in enumerate(drawn) if "plan" in t]
    assert plans == [0, round(PLAN_REFRESH_S / PERIOD_S), round(2 * PLAN_REFRESH_S / PERIOD_S)]
    assert topics(scene.feed("control/footholds", footholds(2.5))) == ["plan"]  # at once
    assert b"footholds" in scene.feed("sensors/joints", joints(3.5))[-1][1].encode()
    # Time going back (a new run on the bus) draws the plan again at once.
    assert "plan" in topics(scene.feed("sensors/joints", joints(0.0)))


def test_the_body_is_placed_only_from_fresh_pose_inputs() -> None:
    scene = Scene(CFG)
    assert scene.feed("sensors/imu", imu(1.0)) == [] and scene.feed("control/feet", feet(1.0)) == []
    placed = scene.feed("sensors/joints", joints(1.0))[0][1].encode()
    assert b"world" in placed  # world -> body: the only frame with the world as parent
    late = 1.0 + max(CFG.timing.max_age_feet_s, CFG.timing.max_age_imu_s) + PERIOD_S
    stale = scene.feed("sensors/joints", joints(late))[0][1].encode()
    assert b"world" not in stale and b"leg1_hip" in stale


def test_depth_images_at_most_depth_hz_of_message_time() -> None:
    scene = Scene(CFG, depth_hz=2.0)
    stamps = [k * 0.1 for k in range(21)]  # 10 Hz for 2 s
    drawn = [s for s in stamps if scene.feed("sensors/depth", depth(s, rows=4, cols=6))]
    np.testing.assert_allclose(drawn, [0.0, 0.5, 1.0, 1.5, 2.0])
    every = Scene(CFG, depth_hz=0.0)
    assert all(every.feed("sensors/depth", depth(s, rows=4, cols=6)) for s in stamps)


def test_the_same_messages_draw_the_same_bytes() -> None:
    def run() -> list[tuple[str, bytes]]:
        scene, out = Scene(CFG), []
        for k in range(60):
            t = k * PERIOD_S
            for suffix, msg in (("sensors/imu", imu(t)), ("sensors/joints", joints(t))):
                out += [(topic, fox.encode()) for topic, fox in scene.feed(suffix, msg)]
            out += [(topic, fox.encode()) for topic, fox in scene.feed("control/feet", feet(t))]
        return out

    assert run() == run()
