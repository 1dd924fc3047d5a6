"""The viz frame tree against the shared kinematics, and the pose it shows."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from message_gen import random_message
from recorder_support import imu

from services.viz import foxglove_msgs as fx
from services.viz.core import (
    BODY,
    CAMERA_OPTICAL,
    WORLD,
    Frame,
    body_frame,
    body_pose,
    camera_frames,
    leg_frames,
    leg_points,
    link_frame,
    quat_rpy,
)
from services.viz.layout import layout
from services.viz.node import guarded
from services.viz.scene import POSE_INPUTS, Scene
from shared import messages as m
from shared.config import RobotConfig, load_config
from shared.geometry import body_fk, joint_limits, rot_rpy
from shared.runtime import Counters

CFG = RobotConfig()


def rot(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_in(frames: list[Frame], root: str, child: str) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of `child` in `root`, composed along the tree."""
    by_child = {f.child: f for f in frames}
    r, t = np.eye(3), np.zeros(3)
    while child != root:
        f = by_child[child]
        r, t = rot(f.rotation) @ r, rot(f.rotation) @ t + f.translation
        child = f.parent
    return r, t


def random_joints(seed: int) -> np.ndarray:
    lo, hi = joint_limits(CFG)
    return np.random.default_rng(seed).uniform(lo, hi)


def test_leg_chain_reproduces_forward_kinematics() -> None:
    for seed in range(5):
        q = random_joints(seed)
        frames = leg_frames(CFG, q)
        feet = np.array([pose_in(frames, BODY, link_frame(leg, "foot"))[1] for leg in range(1, 7)])
        np.testing.assert_allclose(feet, body_fk(CFG, q), atol=1e-12)
        points = leg_points(CFG, q)
        np.testing.assert_allclose(points[:, -1], feet, atol=1e-12)
        for k, link in ((1, "femur"), (2, "tibia")):  # the skeleton's joints are the frames'
            origins = [pose_in(frames, BODY, link_frame(leg, link))[1] for leg in range(1, 7)]
            np.testing.assert_allclose(points[:, k], origins, atol=1e-12)


def test_body_frame_and_camera() -> None:
    rpy = np.array([0.1, -0.2, 2.5])
    np.testing.assert_allclose(rot(quat_rpy(*rpy)), rot_rpy(*rpy), atol=1e-12)
    frames = [body_frame(np.array([1.0, 2.0, 0.1]), rpy), *camera_frames(CFG)]
    r, t = pose_in(frames, BODY, CAMERA_OPTICAL)
    tilt = np.radians(CFG.camera.tilt_deg)
    np.testing.assert_allclose(r @ [0, 0, 1], [np.cos(tilt), 0, -np.sin(tilt)], atol=1e-12)
    np.testing.assert_allclose(r @ [1, 0, 0], [0, -1, 0], atol=1e-12)  # image x: to the right
    np.testing.assert_allclose(t, [CFG.camera.forward_m, 0, CFG.camera.height_m])
    r_world, t_world = pose_in(frames, WORLD, BODY)
    np.testing.assert_allclose(r_world, rot_rpy(*rpy), atol=1e-12)
    np.testing.assert_allclose(t_world, [1.0, 2.0, 0.1])


def feet_msg(pose: list[float]) -> m.FootTargets:
    return m.FootTargets(
        stamp=0.0,
        tick=0,
        feet=np.zeros((6, 3)),
        swing=np.zeros(6, bool),
        body_pose=np.array(pose),
        phase=0.0,
        step_frequency_hz=0.0,
        step_index=0,
        state="standing",
        footing=np.zeros(6, np.uint8),
    )


def test_body_pose_prefers_the_planner_estimate() -> None:
    att = imu(1.0)
    fix = m.LpsFix(stamp=1.0, position=np.array([5.0, 6.0, 0.1]), valid=True)
    pos, rpy = body_pose(feet_msg([1.0, 2.0, 0.1, 0.3]), att, fix)
    np.testing.assert_allclose(pos, [1.0, 2.0, 0.1])
    np.testing.assert_allclose(rpy, [att.roll, att.pitch, 0.3])
    pos, rpy = body_pose(None, att, fix)
    np.testing.assert_allclose(pos, [5.0, 6.0, 0.1])
    assert rpy[2] == att.yaw
    invalid = m.LpsFix(stamp=1.0, position=np.zeros(3), valid=False)
    assert body_pose(None, att, invalid) is None and body_pose(None, None, None) is None


def test_shipped_layout_is_current() -> None:
    """docs/foxglove-layout.json is what `python -m services.viz.layout` writes."""
    shipped = (Path(__file__).resolve().parent.parent / "docs" / "foxglove-layout.json").read_text()
    assert shipped == layout(load_config().name) + "\n"
    content = json.loads(shipped)["content"]
    panels = [
        content["items"][0]["content"],
        *(i["content"] for i in content["items"][1]["content"]["items"]),
    ]
    assert [p["panelType"] for p in panels] == ["ThreeDee", "Image", "Plot", "Plot"]
    assert panels[1]["config"]["imageMode"]["imageTopic"] == "hexapod/hx1/viz/depth"


# --- nothing a valid message holds crashes the viz (issue 9) --------------------------------


def viz_messages(seed: int) -> list[object]:
    """What the viz scene draws from generated valid messages (`services/viz/scene.py`), the
    pose inputs fresh or not."""
    rng = np.random.default_rng(seed)
    js = random_message(m.JointState, rng)
    scene, out = Scene(CFG, depth_hz=0.0), []
    for suffix, cls in (
        ("control/feet", m.FootTargets),
        ("sensors/imu", m.Imu),
        ("sensors/lps", m.LpsFix),
        ("guidance/mission", m.Mission),
        ("control/footholds", m.Footholds),
        ("sensors/depth", m.DepthImage),
    ):
        msg = random_message(cls, rng)
        if suffix in POSE_INPUTS and rng.integers(2):
            msg = dataclasses.replace(msg, stamp=js.stamp)
        out += scene.feed(suffix, msg)
    out += scene.feed("sensors/joints", js)
    assert {t for t, _ in out} == {"plan", "depth", "transforms", "robot", "joints"}
    return [fox for _, fox in out]


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_valid_messages_never_crash_the_viz(seed: int) -> None:
    for msg in viz_messages(seed):
        assert isinstance(msg.encode(), bytes)  # an empty plan (no footholds yet) encodes to b""


def test_footholds_with_one_foothold_per_leg_missing_are_decode_errors() -> None:
    """A Footholds with 3 legs and 2 footholds crashed the viz's plan (zip strict)."""
    good = m.Footholds(
        stamp=1.0,
        step_index=1,
        legs=np.array([1, 3, 5]),
        world_xy=np.zeros((2, 2)),
        support_legs=np.array([2, 4, 6]),
        support_world=np.zeros((3, 3)),
        support_body=np.zeros((3, 3)),
        body_pose=np.zeros(4),
    )
    with pytest.raises(m.DecodeError, match="legs 3, world_xy 2"):
        m.decode(m.Footholds, good.encode())


@pytest.mark.parametrize("stamp", [1e18, 5e9, -1.0])
def test_foxglove_timestamps_of_any_stamp(stamp: float) -> None:
    """Defect 3: a stamp of 1e18 overflowed the uint32 seconds and killed the viz."""
    assert fx.timestamp(stamp).sec <= 2**32 - 1


def test_a_failing_viz_handler_is_counted_and_dropped() -> None:
    node = SimpleNamespace(counters=Counters(), log_limited=lambda tag, text: None)
    seen = []

    def handler(msg: int) -> None:
        seen.append(1 / msg)

    run = guarded(node, "sensors/joints", handler)  # type: ignore[arg-type]
    for msg in (1, 0, 2):
        run(msg, None)  # type: ignore[arg-type]  (the handlers take no inputs of the tick)
    assert seen == [1.0, 0.5] and node.counters["handler_errors"] == 1
