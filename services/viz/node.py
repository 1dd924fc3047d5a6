"""The viz node: the robot for Foxglove, live and in the recording (docs/foxglove.md).

Every Foxglove message goes to the foxglove-sdk websocket server (`--port`, default 8765) and,
protobuf-encoded, to the bus as `viz/<topic>` with encoding `application/protobuf;<schema>`,
so the recorder stores it with its `foxglove.*` schema. Live and recorded topics carry the
same name, the full key `hexapod/<robot>/viz/<topic>`, so one layout serves both:

- `transforms` (foxglove.FrameTransforms): world -> body (the robot's own pose estimate),
  every leg link from the measured joints, the camera; per sensors/joints message;
- `robot` (foxglove.SceneUpdate): body box and leg skeleton, with the transforms;
- `plan` (foxglove.SceneUpdate): predicted footholds, waypoints and ground track (from
  guidance/mission: start, then the waypoints); on change and every second;
- `depth` (foxglove.RawImage): the depth frame, 16UC1 millimetres, at most `--depth-hz`;
- `joints` (foxglove.JointStates): the measured joint states.

The viz only observes: it is never part of the lockstep and drives nothing. So a handler that
fails on one message (`guarded`) counts it in `handler_errors`, logs it and drops it, instead
of ending the process as the runtime does for the controllers.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any, TypeVar

import foxglove
import numpy as np
import zenoh

from services.viz import foxglove_msgs as fx
from services.viz.core import (
    body_frame,
    body_pose,
    camera_frames,
    leg_frames,
    leg_points,
)
from shared import keys
from shared.messages import DepthImage, Footholds, JointState, Mission
from shared.runtime import Handler, Node, Service, Tick, service_main

M = TypeVar("M")
PLAN_REFRESH_S = 1.0  # the plan again for clients that connect later


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", type=int, default=8765, help="Foxglove websocket port (default 8765)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to serve on (default 127.0.0.1; 0.0.0.0 to reach it from another host)",
    )
    p.add_argument(
        "--depth-hz",
        type=float,
        default=2.0,
        help="at most this many depth images a second (default 2; 0: every frame): each one "
        "is recorded a second time, as viz/depth",
    )


class VizOut:
    """Each message to the live server and to the bus, under one topic name."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self._out: dict[str, tuple[foxglove.Channel, zenoh.Publisher]] = {}

    def put(self, topic: str, msg: Any) -> None:
        out = self._out.get(topic)
        if out is None:
            key = keys.viz_key(topic, self.node.robot)
            schema = msg.get_schema()
            live = foxglove.Channel(key, schema=schema, message_encoding=schema.encoding)
            encoding = zenoh.Encoding(f"application/{schema.encoding}").with_schema(schema.name)
            out = self._out[topic] = (
                live,
                self.node.session.declare_publisher(key, encoding=encoding),
            )
        data = msg.encode()
        out[0].log(data, log_time=time.time_ns())
        out[1].put(data)
        self.node.counters.add("msgs_out")


def guarded(node: Node, name: str, handler: Callable[[M], None]) -> Handler:
    """`handler` as an event handler, its errors counted (`handler_errors`), logged and the
    message dropped."""

    def run(msg: M, _tick: Tick) -> None:
        try:
            handler(msg)
        except Exception as exc:  # one bad message must not stop the viz
            node.counters.add("handler_errors")
            node.log_limited(f"handler:{name}", f"dropped a {name} message: {exc!r:.200}")

    return run


class Plan:
    """The latest footholds and the ground track (start, then the waypoints)."""

    def __init__(self) -> None:
        self.footholds: Footholds | None = None
        self.track: np.ndarray | None = None
        self.sent = -np.inf


def build(node: Node, args: argparse.Namespace) -> Service:
    cfg, timing = node.cfg, node.cfg.timing
    server = foxglove.start_server(name=f"hexapod {node.robot}", host=args.host, port=args.port)
    node.on_shutdown(server.stop)
    node.details["port"] = server.port
    out = VizOut(node)
    feet = node.subscribe("control/feet", max_age_s=timing.max_age_feet_s)
    imu = node.subscribe("sensors/imu", max_age_s=timing.max_age_imu_s)
    lps = node.subscribe("sensors/lps", max_age_s=timing.max_age_lps_s)
    static = camera_frames(cfg)
    plan = Plan()

    def send_plan(stamp: float) -> None:
        waypoints = None if plan.track is None else plan.track[1:]
        out.put("plan", fx.plan_scene(plan.footholds, waypoints, plan.track, stamp))
        plan.sent = time.monotonic()

    def on_joints(msg: JointState) -> None:
        pose = body_pose(feet.fresh(msg.stamp), imu.fresh(msg.stamp), lps.fresh(msg.stamp))
        frames = ([body_frame(*pose)] if pose else []) + leg_frames(cfg, msg.position) + static
        out.put("transforms", fx.transforms(frames, msg.stamp))
        out.put("robot", fx.robot_scene(cfg, leg_points(cfg, msg.position), msg.stamp))
        out.put("joints", fx.joint_states(msg))
        if time.monotonic() - plan.sent >= PLAN_REFRESH_S:
            send_plan(msg.stamp)

    def on_footholds(msg: Footholds) -> None:
        plan.footholds = msg
        send_plan(msg.stamp)

    def on_track(msg: Mission) -> None:
        plan.track = np.asarray(msg.waypoints, float)
        send_plan(msg.stamp)

    last_depth = -np.inf

    def on_depth(msg: DepthImage) -> None:
        nonlocal last_depth
        if args.depth_hz <= 0 or msg.stamp - last_depth >= 1.0 / args.depth_hz - 1e-6:
            last_depth = msg.stamp
            out.put("depth", fx.depth_image(msg))

    return Service(
        on={
            node.subscribe(suffix): guarded(node, suffix, handler)
            for suffix, handler in (
                ("sensors/joints", on_joints),
                ("control/footholds", on_footholds),
                ("guidance/mission", on_track),
                ("sensors/depth", on_depth),
            )
        }
    )


def main() -> int:
    return service_main("viz", "The robot for Foxglove, live and recorded.", build, add_args)
