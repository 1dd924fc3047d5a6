"""The real legs, tilt and guidance processes on a private bus, driven tick by tick in lockstep
by a test-side sim (clock, IMU, LPS) and planner (control/feet), like services/sim would."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import running_nodes, wait_until
from recorder_support import clock

from shared import messages as m
from shared.config import RobotConfig
from shared.geometry import body_fk, neutral_feet
from shared.keys import status_key
from shared.runtime import Node

ROOT = Path(__file__).resolve().parent.parent
SERVICES = ("legs", "tilt", "guidance")
CFG = RobotConfig()
DT = CFG.control_period_s
IMU_ROLL, IMU_PITCH = math.radians(1.5), math.radians(-1.0)  # a body the tilt never levels
pytestmark = pytest.mark.integration


@pytest.fixture
def processes(bus_env: dict[str, str], tmp_path: Path) -> Iterator[dict[str, subprocess.Popen]]:
    scenario = tmp_path / "line.yaml"
    scenario.write_text("name: line\nduration_s: 10\nwaypoints: [[1.0, 0.0], [2.0, 0.0]]\n")
    extra = {"guidance": ["--scenario", str(scenario)]}
    procs, logs = {}, {name: (tmp_path / f"{name}.log").open("w") for name in SERVICES}
    for name in SERVICES:
        procs[name] = subprocess.Popen(
            [sys.executable, "-m", f"services.{name}", *extra.get(name, [])],
            env=bus_env,
            cwd=ROOT,
            stdout=logs[name],
            stderr=subprocess.STDOUT,
        )
    try:
        yield procs
    finally:
        for p in procs.values():
            p.terminate()
        for name, p in procs.items():
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            logs[name].close()
            if p.returncode:
                print(
                    f"--- {name} exited {p.returncode}:\n{(tmp_path / f'{name}.log').read_text()}"
                )


@pytest.fixture
def bus(bus_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, Node]]:
    with running_nodes(bus_env, monkeypatch, ("sim", "planner")) as nodes:
        yield nodes


class Bench:
    """Publishes one tick the way the sim and the planner do, and reads the answers."""

    def __init__(self, sim: Node, planner: Node) -> None:
        self.sim, self.planner = sim, planner
        self.clock = sim.publisher("clock")
        self.imu = sim.publisher("sensors/imu")
        self.lps = sim.publisher("sensors/lps")
        self.feet_out = planner.publisher("control/feet")
        self.raw_feet = planner.session.declare_publisher(planner.key("control/feet"))
        self.joints = sim.subscribe("cmd/joints")
        self.tilt = sim.subscribe("control/tilt")
        self.motion = sim.subscribe("control/motion")
        self.progress = sim.subscribe("guidance/progress")
        self.legs_status: list[m.ServiceStatus] = []
        self._status_sub = sim.session.declare_subscriber(
            status_key("legs", sim.robot),
            lambda s: self.legs_status.append(m.decode(m.ServiceStatus, s.payload.to_bytes())),
        )

    @staticmethod
    def feet(k: int) -> np.ndarray:
        """Foot targets that change every tick (1 mm steps, well within the servo speed)."""
        return neutral_feet(CFG) + 0.01 * math.sin(0.1 * k) * np.array([1.0, 0.5, 1.0])

    def tick(self, k: int) -> None:
        stamp = k * DT
        self.imu.put(
            m.Imu(
                stamp=stamp,
                roll=IMU_ROLL,
                pitch=IMU_PITCH,
                yaw=0.0,
                gyro=np.zeros(3),
                accel=np.array([0.0, 0.0, 9.81]),
            )
        )
        self.lps.put(m.LpsFix(stamp=stamp, position=np.zeros(3), valid=True))
        # Like the sim: the clock lists the sensor samples of its tick.
        self.clock.put(clock(k, DT, ("sensors/imu", "sensors/lps")))
        time.sleep(0.005)  # the planner answers the clock a little later: legs must wait for it
        self.feet_out.put(
            m.FootTargets(
                stamp=stamp,
                tick=k,
                feet=self.feet(k),
                swing=np.zeros(6, bool),
                body_pose=np.zeros(4),
                phase=0.0,
                step_frequency_hz=1.0,
                step_index=0,
                state="walking",
                footing=np.zeros(6, np.uint8),
            )
        )

    def answered(self, k: int, timeout_s: float) -> bool:
        """cmd/joints, control/tilt and control/motion of tick k all arrived."""
        stamp = k * DT
        return all(
            (msg := inp.wait_stamp(stamp, timeout_s)) is not None and abs(msg.stamp - stamp) < 1e-9
            for inp in (self.joints, self.tilt, self.motion)
        )

    def realised(self, k: int) -> bool:
        """The joints of tick k realise this tick's feet under the previous tick's tilt (legs
        reads the tilt one tick late, so the tilt service is off the tick's critical path)."""
        cmd, tilt = self.joints.latest, self.tilt.at((k - 1) * DT, 0.0)
        if cmd.tick != k or tilt is None or abs(tilt.stamp - (k - 1) * DT) > 1e-9:
            return False
        expected = self.feet(k).copy()  # with sec. 3.4's height offsets of the tilt
        expected[:, 2] += expected[:, 0] * math.sin(tilt.pitch) - expected[:, 1] * math.sin(
            tilt.roll
        )
        return bool(np.allclose(body_fk(CFG, cmd.position), expected, rtol=0.0, atol=1e-9))

    def status_after(self, stamp: float, timeout_s: float = 3.0) -> m.ServiceStatus:
        assert wait_until(
            lambda: self.legs_status and self.legs_status[-1].bus_time >= stamp - 1e-9, timeout_s
        )
        return self.legs_status[-1]


def test_legs_tilt_guidance_answer_every_tick_in_lockstep(processes, bus) -> None:
    side = Bench(bus["sim"], bus["planner"])
    assert wait_until(lambda: set(SERVICES) <= side.sim.alive, 20.0), "services did not start"
    # Warm-up: until every subscription is routed and one tick is realised end to end.
    warm = 0
    side.tick(warm)
    while not (side.answered(warm, 0.2) and side.realised(warm)):
        warm += 1
        assert warm < 100, "no tick was realised by legs, tilt and guidance"
        side.tick(warm)
    baseline = side.status_after(warm * DT)
    for k in range(warm + 1, warm + 61):
        side.tick(k)
        assert side.answered(k, CFG.timing.lockstep_timeout_s), f"tick {k} not answered"
        cmd, tilt = side.joints.latest, side.tilt.latest
        assert cmd.tick == k and np.all(np.isfinite(cmd.position))
        assert tilt.state == "active" and tilt.roll < 0 and tilt.pitch > 0  # against the IMU
        # Legs waited for the feet of tick k and took the tilt of tick k - 1 exactly: any other
        # pairing would be off by ~0.1-1 mm.
        assert side.realised(k), f"tick {k}: the joints do not realise this tick's inputs"
        motion, progress = side.motion.latest, side.progress.latest
        assert motion.speed == pytest.approx(CFG.guidance.cruise_speed_mps)
        assert motion.crab == pytest.approx(0.0) and progress.state == "tracking"
    # A malformed payload on control/feet is counted and dropped; legs keeps answering.
    side.raw_feet.put(np.random.default_rng(0).bytes(64))
    for k in range(warm + 61, warm + 71):
        side.tick(k)
        assert side.answered(k, CFG.timing.lockstep_timeout_s), f"tick {k} not answered"
        assert side.joints.latest.tick == k and side.realised(k)
    status = side.status_after(k * DT)
    assert status.counters.get("decode_errors") == 1
    assert status.state == "tracking"
    # No lockstep wait ran out after the warm-up: every tick had its feet and tilt in time.
    assert status.counters.get("sync_timeouts", 0) == baseline.counters.get("sync_timeouts", 0)
    for p in processes.values():
        assert p.poll() is None, "a service exited"
        p.terminate()
    assert [p.wait(10) for p in processes.values()] == [0, 0, 0]  # clean shutdown on SIGTERM


@pytest.mark.parametrize("service", SERVICES)
def test_legs_tilt_guidance_have_a_help_text(service: str) -> None:
    out = subprocess.run(
        [sys.executable, "-m", f"services.{service}", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    )
    assert "paper sec. 3." in out.stdout
