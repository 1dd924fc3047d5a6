"""The height service as a process on a private bus: depth frames and foot targets in, a
Footholds request triggers a snapshot and a HeightReply with the request's stamp, the
snapshot tagged with the pose (never an initialising planner's zero pose) and the IMU's roll
and pitch at the depth frame's stamp; query times in the status."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from services.height.frames import CameraMount
from services.height.synthetic import Intrinsics, box_on_floor, render_depth
from shared import messages as m
from shared.config import RobotConfig
from shared.keys import status_key
from shared.runtime import BusOptions, Node

ROOT = Path(__file__).resolve().parent.parent
CFG = RobotConfig()
CAM = CFG.camera
INTR = Intrinsics(CAM.width_px, CAM.height_px, CAM.fx_px, CAM.fy_px, CAM.cx_px, CAM.cy_px)
BOX = box_on_floor(0.40, 0.0, 0.16, 0.20, 0.05)  # top from world x 0.32 to 0.48
TILT = (0.03, -0.05)  # body roll, pitch (rad) while the frame is taken


def pose_at(t: float) -> np.ndarray:
    """The body walks along +x at 0.5 m/s; at t = 1.0 it is at the origin."""
    return np.array([0.5 * (t - 1.0), 0.0, CFG.gait.body_height_m, 0.0])


def wait_for(get: Callable[[], Any], timeout_s: float) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = get()
        if value is not None:
            return value
        time.sleep(0.01)
    return None


def raw_publisher(node: Node, suffix: str) -> zenoh.Publisher:
    """A plain Zenoh publisher: its matching status tells when the service's input is routed."""
    return node.session.declare_publisher(node.key(suffix))


@pytest.fixture
def bus(bus_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Iterator[Node]:
    for k in ("HEXAPOD_ZENOH_PORT", "HEXAPOD_ROBOT"):
        monkeypatch.setenv(k, bus_env[k])
    service = subprocess.Popen([sys.executable, "-m", "services.height"], env=bus_env, cwd=ROOT)
    node = Node("height_test", CFG, BusOptions.from_env())
    try:
        yield node
    finally:
        node.close()
        service.terminate()
        assert service.wait(10) == 0  # SIGTERM is a clean stop


@pytest.mark.integration
def test_footholds_request_gets_a_reply_with_its_stamp(bus: Node) -> None:
    replies = bus.subscribe("height/reply")
    statuses: list[m.ServiceStatus] = []
    bus.session.declare_subscriber(
        status_key("height", bus.robot),
        lambda sample: statuses.append(m.decode(m.ServiceStatus, sample.payload.to_bytes())),
    )
    feet_out, imu_out, depth_out, request_out = (
        raw_publisher(bus, k)
        for k in ("control/feet", "sensors/imu", "sensors/depth", "control/footholds")
    )

    def height_status(queries: int) -> m.ServiceStatus | None:
        """The latest status of the service once it has answered `queries` requests."""
        s = statuses[-1] if statuses else None
        n = s.details.get("height_query_ms", {}).get("n", 0) if s else -1
        return s if n == queries else None

    assert wait_for(lambda: height_status(0), 15.0) is not None
    for pub in (feet_out, imu_out, depth_out, request_out):  # the inputs are routed to us
        assert wait_for(lambda pub=pub: pub.matching_status.matching or None, 5.0)

    # the body pitched up 3 deg and rolled 2 deg: read as level, the floor would be 1-3 cm off
    depth = render_depth(pose_at(1.0), CameraMount.from_config(CAM), INTR, (BOX,), attitude=TILT)
    image = m.DepthImage(
        stamp=1.0, depth=depth, fx=INTR.fx, fy=INTR.fy, cx=INTR.cx, cy=INTR.cy, depth_scale_m=1e-3
    )
    # paced like the control rate (the service conflates bursts); an initialising planner's
    # zero pose at the frame's own stamp is no pose: the snapshot interpolates the others
    for msg in (feet(0.98), feet(1.0, initialising=True), feet(1.02)):
        feet_out.put(msg.encode())
        imu_out.put(imu(msg.stamp).encode())
        time.sleep(0.05)
    depth_out.put(image.encode())
    # delivery, as the startup waits above: 5 s was too short beside a loaded xdist worker
    assert wait_for(lambda: statuses[-1].counters.get("msgs_in", 0) >= 7 or None, 15.0)
    # 0.34 is 2 cm onto the box: read with the request's pose (5 cm ahead) it would be floor
    xy = np.array([[0.34, 0.0], [0.29, 0.0], [0.40, 0.2]])
    request_out.put(footholds(1.1, 7, xy).encode())
    reply = wait_for(lambda: replies.latest, 5.0)
    assert reply is not None
    assert reply.stamp == 1.1 and reply.step_index == 7
    np.testing.assert_array_equal(reply.legs, [1, 3, 5])
    np.testing.assert_array_equal(reply.valid, True)
    np.testing.assert_allclose(reply.height, [0.05, 0.0, 0.0], atol=0.002)
    np.testing.assert_array_equal(reply.snapshot, 0)
    np.testing.assert_allclose(reply.snapshot_age_s, 0.1, atol=1e-9)

    # no new frame since: the same snapshot answers, older; none is stored twice
    request_out.put(footholds(1.3, 8, xy).encode())
    reply = wait_for(lambda: r if (r := replies.latest).stamp == 1.3 else None, 5.0)
    assert reply is not None
    np.testing.assert_array_equal(reply.snapshot, 0)
    np.testing.assert_allclose(reply.snapshot_age_s, 0.3, atol=1e-9)

    s = wait_for(lambda: height_status(2), 5.0)
    assert s is not None
    assert s.details["height_query_ms"]["median"] > 0
    assert s.details["height_query_ms"]["p99"] >= s.details["height_query_ms"]["median"]
    assert s.counters["snapshots_taken"] == 1 and s.counters["snapshot_repeated"] == 1
    assert "snapshot_level" not in s.counters  # the attitude at the frame was known
    assert s.details["snapshots"] == 1 and s.state == "running"


def imu(t: float) -> m.Imu:
    return m.Imu(stamp=t, roll=TILT[0], pitch=TILT[1], yaw=0.0, gyro=np.zeros(3), accel=np.zeros(3))


def feet(t: float, initialising: bool = False) -> m.FootTargets:
    return m.FootTargets(
        stamp=t,
        tick=round(t * 50),
        feet=np.zeros((6, 3)),
        swing=np.zeros(6, bool),
        body_pose=np.zeros(4) if initialising else pose_at(t),
        phase=0.0,
        step_frequency_hz=0.0 if initialising else 1.0,
        step_index=0,
        state="initialising" if initialising else "walking",
        footing=np.zeros(6, np.uint8),
    )


def footholds(t: float, step: int, xy: np.ndarray) -> m.Footholds:
    return m.Footholds(
        stamp=t,
        step_index=step,
        legs=np.array([1, 3, 5]),
        world_xy=xy,
        support_legs=np.array([2, 4, 6]),
        support_world=np.zeros((3, 3)),
        support_body=np.zeros((3, 3)),
        body_pose=pose_at(t),
    )
