"""Body tilt controller node: clock-triggered, syncs sensors/imu, publishes control/tilt every
tick with the controller state."""

from __future__ import annotations

import argparse

import numpy as np

from services.tilt.core import TiltController
from shared.messages import Clock, TiltCommand
from shared.runtime import Node, service_main


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--roll-deg", type=float, default=0.0, help="desired body roll (deg, default 0: level)"
    )
    p.add_argument(
        "--pitch-deg", type=float, default=0.0, help="desired body pitch (deg, default 0: level)"
    )


def build(node: Node, args: argparse.Namespace) -> None:
    imu = node.subscribe("sensors/imu", max_age_s=node.cfg.timing.max_age_imu_s)
    out = node.publisher("control/tilt")
    desired = np.radians([args.roll_deg, args.pitch_deg])
    tilt = node.per_epoch(
        lambda: TiltController(node.cfg.tilt, desired, max_dt_s=node.cfg.timing.max_age_imu_s)
    )
    node.details["desired_deg"] = [args.roll_deg, args.pitch_deg]

    def on_tick(clock: Clock) -> None:
        (msg,) = node.sync(clock, imu)
        result = tilt.current.update(clock.stamp, None if msg is None else (msg.roll, msg.pitch))
        node.state = result.state.value
        roll, pitch = (float(v) for v in result.command)
        out.put(TiltCommand(stamp=clock.stamp, roll=roll, pitch=pitch, state=node.state))

    node.on_clock(on_tick)


def main() -> int:
    return service_main("tilt", "Body tilt controller (paper sec. 3.4).", build, add_args)
