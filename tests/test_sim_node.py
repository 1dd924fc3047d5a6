"""The sim process on a private bus, answered by a test-side `legs` that holds the stance."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from shared import messages as m
from shared.config import load_config
from shared.geometry import body_ik, neutral_feet
from shared.runtime import Node

ROOT = Path(__file__).resolve().parent.parent
DURATION_S = 2.0


@pytest.mark.integration
def test_sim_runs_lockstep_with_a_hold_pose_controller(bus_env, monkeypatch):
    for k in ("HEXAPOD_ZENOH_PORT", "HEXAPOD_ROBOT"):
        monkeypatch.setenv(k, bus_env[k])
    cfg = load_config()
    stance, _ = body_ik(cfg, neutral_feet(cfg))
    legs = Node("legs", cfg)  # the publisher the sim's lockstep waits for
    cmd = legs.publisher("cmd/joints")
    clocks: list[m.Clock] = []
    runs: list[m.RunInfo] = []
    depth: list[m.DepthImage] = []
    ended = threading.Event()

    def answer(clock: m.Clock) -> None:
        clocks.append(clock)
        cmd.put(m.JointCommand(stamp=clock.stamp, tick=clock.tick, position=stance))

    def on_run(info: m.RunInfo) -> None:
        runs.append(info)
        if info.event == "end":
            ended.set()

    def listen(suffix: str, cls: type[m.Message], fn) -> None:
        subs.append(
            legs.session.declare_subscriber(
                legs.key(suffix), lambda s: fn(m.decode(cls, s.payload.to_bytes()))
            )
        )

    subs: list = []
    listen("clock", m.Clock, answer)
    listen("run", m.RunInfo, on_run)
    listen("sensors/depth", m.DepthImage, depth.append)
    runner = threading.Thread(target=legs.run, daemon=True)  # declares alive/legs
    runner.start()
    sim = subprocess.Popen(
        [sys.executable, "-m", "services.sim", "--duration", str(DURATION_S), "--wait-for", "legs"],
        env=bus_env,
        cwd=ROOT,
    )
    try:
        rc = sim.wait(60)
    finally:
        if sim.poll() is None:
            sim.kill()
        legs.stop()
        runner.join(10)
    assert rc == 0
    assert ended.wait(1.0)
    n = round(DURATION_S * cfg.timing.control_rate_hz)
    assert [c.tick for c in clocks] == list(range(n + 1))
    assert all(c.lockstep for c in clocks)
    assert np.allclose([c.stamp for c in clocks], np.arange(n + 1) * cfg.control_period_s)
    start, end = runs
    assert (start.event, end.event) == ("start", "end")
    assert end.ticks == n and end.missed_ticks == 0
    assert len(depth) == round(DURATION_S * cfg.camera.rate_hz) + 1
    assert depth[0].depth.shape == (cfg.camera.height_px, cfg.camera.width_px)
