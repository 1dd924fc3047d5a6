"""Helpers for the recorder, replay, report and viz tests: a test node on the private bus,
service processes, and message factories."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from shared import messages as m
from shared.config import RobotConfig
from shared.runtime import BusOptions, Node

ROOT = Path(__file__).resolve().parent.parent


def start_service(env: dict[str, str], name: str, *args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", f"services.{name}", *args],
        env=env,
        cwd=ROOT,
        stderr=subprocess.PIPE,
    )


def wait_until(cond: Callable[[], Any], timeout_s: float = 10.0) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = cond()
        if value:
            return value
        time.sleep(0.02)
    raise TimeoutError("condition not met in time")


class StatusWatch:
    """The latest status message of each service on the bus."""

    def __init__(self, node: Node) -> None:
        self.latest: dict[str, m.ServiceStatus] = {}
        node.subscribe("status/*")._listeners.append(self._on)

    def _on(self, msg: m.ServiceStatus) -> None:
        self.latest[msg.service] = msg

    def wait(self, service: str, cond: Callable[[m.ServiceStatus], bool] = bool) -> Any:
        try:
            return wait_until(lambda: (s := self.latest.get(service)) is not None and cond(s) and s)
        except TimeoutError:
            raise TimeoutError(f"last status of {service}: {self.latest.get(service)}") from None


def bus_node(robot: str) -> Node:
    """A node for the test process itself (the caller sets the bus environment)."""
    return Node("tester", RobotConfig(), dataclasses.replace(BusOptions.from_env(), robot=robot))


def imu(stamp: float) -> m.Imu:
    return m.Imu(
        stamp=stamp,
        roll=0.01 * stamp,
        pitch=-0.02,
        yaw=0.5,
        gyro=np.zeros(3),
        accel=np.array([0.0, 0.0, 9.81]),
    )


def clock(
    tick: int, period_s: float = 0.02, sensors: tuple[str, ...] = ("sensors/imu",)
) -> m.Clock:
    """Tick `tick`, listing the `sensors` as published at it (as the sim does)."""
    stamp = tick * period_s
    return m.Clock(stamp=stamp, tick=tick, period_s=period_s, lockstep=True,
                   sources=dict.fromkeys(sensors, stamp))  # fmt: skip


def depth(stamp: float, rows: int = 240, cols: int = 424) -> m.DepthImage:
    img = (np.arange(rows * cols, dtype="<u2") % 3000).reshape(rows, cols)
    return m.DepthImage(
        stamp=stamp, depth=img, fx=213.5, fy=213.5, cx=211.0, cy=117.0, depth_scale_m=0.001
    )
