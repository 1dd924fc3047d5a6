"""The node example of docs/architecture.md is the real shape of a node: its code block, run
as a service on a real Zenoh hub, answers every lockstep tick with this tick's IMU sample, as
the real tilt node (services/tilt/node.py) does."""

from __future__ import annotations

import re
import threading
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import recorder_support
from conftest import ROOT, running_nodes, wait_until

from shared import messages as m
from shared.config import RobotConfig
from shared.runtime import BusOptions, Node

pytestmark = pytest.mark.integration

DT = 0.02  # s, the default control period


def example_source(doc: Path = ROOT / "docs" / "architecture.md") -> str:
    """The first python block after the heading `## A node`."""
    section = doc.read_text().split("## A node", 1)[1]
    found = re.search(r"```python\n(.*?)```", section, re.S)
    assert found, "docs/architecture.md: no python block under '## A node'"
    return found.group(1)


def test_the_documented_node_serves_every_tick(
    bus_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    example: dict[str, object] = {}
    exec(compile(example_source(), "docs/architecture.md", "exec"), example)
    with running_nodes(bus_env, monkeypatch, ("sim",)) as nodes:
        sim = nodes["sim"]
        tilt = Node("tilt", RobotConfig(), BusOptions.from_env())
        tilt.serve(example["build"](tilt, SimpleNamespace()))  # type: ignore[operator]
        runner = threading.Thread(target=tilt.run, daemon=True)
        runner.start()
        try:
            clock, imu = sim.publisher("clock"), sim.publisher("sensors/imu")
            answers = sim.subscribe("control/tilt")
            assert wait_until(lambda: "tilt" in sim.alive and "sim" in tilt.alive)

            def tick(k: int, roll: float) -> None:
                imu.put(
                    m.Imu(stamp=k * DT, roll=roll, pitch=0.0, yaw=0.0, gyro=np.zeros(3),
                          accel=np.zeros(3))
                )  # fmt: skip
                clock.put(recorder_support.clock(k))

            # until the subscriptions are routed both ways
            assert wait_until(lambda: (tick(0, 0.0), answers.latest is not None)[1])
            for k in range(1, 40):
                tick(k, 0.1)  # rad: the body rolled; the controller answers against it
                got = answers.wait_stamp(k * DT, timeout_s=10.0)
                assert got is not None and got.stamp == pytest.approx(k * DT)
            assert answers.latest.roll < 0.0  # levelling: the command opposes the roll
            assert tilt.counters["stale_inputs"] == 0
        finally:
            tilt.close()
            runner.join(5.0)  # not still closing its session when the interpreter exits
