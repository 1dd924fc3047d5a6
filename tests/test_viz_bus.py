"""The viz process over a real hub: its live Foxglove server answers a websocket handshake,
and the recorder stores its messages with their foxglove schemas."""

from __future__ import annotations

import base64
import os
import signal
import socket
import time
from pathlib import Path

import numpy as np
from conftest import free_port, wait_port
from recorder_support import StatusWatch, depth, imu, start_service
from test_viz_scene import footholds

from shared import messages as m
from shared.mcaplog import LogFile
from shared.runtime import Node


def websocket_handshake(port: int) -> bytes:
    """An HTTP Upgrade as the Foxglove app sends it; what the server answers in 0.5 s."""
    key = base64.b64encode(os.urandom(16)).decode()
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(
            f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n".encode()
        )
        data, deadline = b"", time.monotonic() + 0.5
        while time.monotonic() < deadline:
            try:
                chunk = s.recv(65536)
            except TimeoutError:
                break
            if not chunk:
                break
            data += chunk
            s.settimeout(max(0.01, deadline - time.monotonic()))
    return data


def publish_walk(node: Node, ticks: int) -> None:
    outs = {
        k: node.publisher(k)
        for k in (
            "sensors/joints",
            "control/feet",
            "sensors/imu",
            "control/footholds",
            "guidance/mission",
            "sensors/depth",
        )
    }
    track = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])  # start, then the waypoints
    outs["guidance/mission"].put(m.Mission(stamp=0.0, waypoints=track))
    for k in range(ticks):
        t = k * 0.02
        outs["sensors/imu"].put(imu(t))
        outs["control/feet"].put(
            m.FootTargets(
                stamp=t,
                tick=k,
                feet=np.zeros((6, 3)),
                swing=np.zeros(6, bool),
                body_pose=np.array([0.01 * k, 0.0, 0.1, 0.0]),
                phase=0.0,
                step_frequency_hz=0.0,
                step_index=0,
                state="walking",
                footing=np.zeros(6, np.uint8),
            )
        )
        outs["sensors/joints"].put(
            m.JointState(
                stamp=t, position=np.full(18, 0.1), velocity=np.zeros(18), effort=np.zeros(18)
            )
        )
        if k % 10 == 0:
            outs["sensors/depth"].put(depth(t, rows=24, cols=32))
            outs["control/footholds"].put(footholds(t))
        time.sleep(0.005)


def test_viz_serves_foxglove_and_is_recorded(
    bus_env: dict[str, str], node: Node, tmp_path: Path
) -> None:
    port = free_port()
    out = tmp_path / "viz.mcap"
    watch = StatusWatch(node)
    recorder = start_service(bus_env, "recorder", "--out", str(out))
    viz = start_service(bus_env, "viz", "--port", str(port))
    try:
        watch.wait("recorder")
        watch.wait("viz")
        wait_port(port)
        publish_walk(node, ticks=40)
        watch.wait("viz", lambda s: s.counters.get("msgs_out", 0) >= 40)  # conflation may skip some
        answer = websocket_handshake(port)
    finally:
        viz.send_signal(signal.SIGTERM)
        assert viz.wait(10) == 0
        time.sleep(0.3)  # the last viz samples reach the recorder
        recorder.send_signal(signal.SIGTERM)
        assert recorder.wait(10) == 0

    assert answer.startswith(b"HTTP/1.1 101 Switching Protocols")
    prefix = f"hexapod/{node.robot}/viz/"
    assert b'"op":"advertise"' in answer and f'"{prefix}transforms"'.encode() in answer
    assert b'"schemaName":"foxglove.FrameTransforms"' in answer

    log = LogFile(out)
    channels: dict[str, tuple[str, str]] = {}
    payloads: dict[str, bytes] = {}
    for r in log.messages():
        if r.topic.startswith(prefix):
            channels[r.suffix] = (r.message_encoding, r.schema_name)
            payloads[r.suffix] = r.data
    assert channels == {
        "viz/transforms": ("protobuf", "foxglove.FrameTransforms"),
        "viz/robot": ("protobuf", "foxglove.SceneUpdate"),
        "viz/plan": ("protobuf", "foxglove.SceneUpdate"),
        "viz/joints": ("protobuf", "foxglove.JointStates"),
        "viz/depth": ("protobuf", "foxglove.RawImage"),
    }
    with open(out, "rb") as f:  # the schema itself is stored: Foxglove decodes without help
        from mcap.reader import make_reader

        schemas = {s.name: s for s in make_reader(f).get_summary().schemas.values()}
    assert schemas["foxglove.FrameTransforms"].encoding == "protobuf"
    assert len(schemas["foxglove.SceneUpdate"].data) > 1000
    tf = payloads["viz/transforms"]  # protobuf strings are plain bytes: every frame is there
    for frame in (b"world", b"body", b"leg1_hip", b"leg6_foot", b"camera_optical"):
        assert frame in tf
    assert b"ground_track" in payloads["viz/plan"] and b"footholds" in payloads["viz/plan"]
