"""The real planner process on a private bus, driven tick by tick in lockstep by test-side
sim (clock, IMU, LPS), guidance (control/motion) and height (height/reply) nodes."""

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
from shared.geometry import neutral_feet
from shared.keys import status_key
from shared.runtime import Node, Service, Tick

ROOT = Path(__file__).resolve().parent.parent
CFG = RobotConfig()
H = CFG.gait.body_height_m  # m: standing on the floor, the LPS fixes say
DT = CFG.control_period_s
TERRAIN_Z = 0.02  # every requested foothold is this high: tripod A steps up on its first step
pytestmark = pytest.mark.integration


@pytest.fixture
def planner(bus_env: dict[str, str], tmp_path: Path) -> Iterator[subprocess.Popen]:
    log = (tmp_path / "planner.log").open("w")
    proc = subprocess.Popen(
        # the safety net under test, the default: a blind foothold's step is held
        [sys.executable, "-m", "services.planner"],
        env=bus_env,
        cwd=ROOT,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()
        if proc.returncode:
            print(
                f"--- planner exited {proc.returncode}:\n{(tmp_path / 'planner.log').read_text()}"
            )


@pytest.fixture
def bus(bus_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, Node]]:
    with running_nodes(bus_env, monkeypatch, ("sim", "guidance", "height")) as nodes:
        yield nodes


class Bench:
    """Publishes one tick the way sim and guidance do; answers footholds like height does."""

    def __init__(self, nodes: dict[str, Node]) -> None:
        sim, guidance, height = nodes["sim"], nodes["guidance"], nodes["height"]
        self.clock = sim.publisher("clock")
        self.imu = sim.publisher("sensors/imu")
        self.lps = sim.publisher("sensors/lps")
        self.motion = guidance.publisher("control/motion")
        self.feet = sim.subscribe("control/feet")
        self.requests: list[m.Footholds] = []
        self._reply = height.publisher("height/reply")
        height.serve(Service(on={height.subscribe("control/footholds"): self.answer}))
        self.status: list[m.ServiceStatus] = []
        self.position = np.array([0.0, 0.0, H])  # m, what the LPS fixes say
        self.known = True  # False: every height unknown (a camera that saw nothing)
        self.fixes = True  # False: no LPS (the pose is the planner's legged odometry)
        self._status_sub = sim.session.declare_subscriber(
            status_key("planner", sim.robot),
            lambda s: self.status.append(m.decode(m.ServiceStatus, s.payload.to_bytes())),
        )

    def answer(self, req: m.Footholds, _tick: Tick) -> None:
        self.requests.append(req)
        n = len(req.legs)
        self._reply.put(
            m.HeightReply(
                stamp=req.stamp,
                step_index=req.step_index,
                legs=req.legs,
                height=np.full(n, TERRAIN_Z if self.known else 0.0),
                valid=np.full(n, self.known),
                snapshot=np.zeros(n, np.int64),
                snapshot_age_s=np.zeros(n),
            )
        )

    def tick(self, k: int, speed: float | None) -> m.FootTargets | None:
        """One tick; `speed` None: no motion command at all."""
        stamp = k * DT
        self.imu.put(
            m.Imu(stamp=stamp, roll=0.0, pitch=0.0, yaw=0.0, gyro=np.zeros(3), accel=np.zeros(3))
        )
        if self.fixes:
            self.lps.put(m.LpsFix(stamp=stamp, position=self.position, valid=True))
        # Like the sim: the clock lists the sensor samples of its tick.
        self.clock.put(clock(k, DT, ("sensors/imu", "sensors/lps")[: 1 + self.fixes]))
        if speed is not None:  # guidance answers the clock; the planner reads it next tick
            time.sleep(0.002)
            self.motion.put(m.MotionCommand(stamp=stamp, speed=speed, crab=0.0, yaw_rate=0.0))
        msg = self.feet.wait_stamp(stamp, CFG.timing.lockstep_timeout_s)
        return msg if msg is not None and abs(msg.stamp - stamp) < 1e-9 else None

    def warm_up(self, speed: float | None) -> int:
        """Tick from 0 until every subscription is routed and the first fixes are averaged
        into a pose; the first tick the planner answered out of initialising."""
        k = 0
        while (out := self.tick(k, speed)) is None or out.state == "initialising":
            k += 1
            assert k < 100, "the planner never answered a tick"
        return k


def test_planner_walks_in_lockstep_and_uses_the_height_replies(planner, bus) -> None:
    side = Bench(bus)
    assert wait_until(lambda: "planner" in bus["sim"].alive, 20.0), "planner did not start"
    warm = side.warm_up(0.0)
    assert side.feet.latest.state == "standing"
    touchdown = None  # foot targets of the first tick after tripod A's first touchdown
    first_step = []
    for k in range(warm + 1, warm + 80):
        out = side.tick(k, 0.1)
        assert out is not None and out.tick == k, f"tick {k} not answered"
        # the motion command of exactly the previous tick is used (the stop of tick `warm`
        # at the first of these ticks), whatever the arrival timing
        assert out.state == ("standing" if k == warm + 1 else "walking")
        assert np.all(np.isfinite(out.feet))
        if out.step_index == 1:
            first_step.append(out.feet)
        if out.step_index == 2 and touchdown is None:
            touchdown = out
    assert touchdown is not None, "tripod A never touched down"
    # footholds at every swing start: tripod A first, each answered before the planner went on
    assert [list(r.legs) for r in side.requests[:2]] == [[1, 3, 5], [2, 4, 6]]
    assert [r.step_index for r in side.requests[:2]] == [1, 2]
    # the reply was used before the first target of the swing went out (lockstep): stepping
    # up, tripod A rises straight up from the ground first (a late reply could only re-solve a
    # moving foot): in the body frame its feet move with the ground, i.e. with the stance feet
    feet = np.array(first_step[:4])
    neutral = neutral_feet(CFG)[:, :2]
    assert np.all(np.diff(feet[:, [0, 2, 4], 2], axis=0) > 0)
    carried = feet[:, [1, 3, 5], :2] - neutral[[1, 3, 5]]
    assert feet[:, [0, 2, 4], :2] - neutral[[0, 2, 4]] == pytest.approx(carried, abs=1e-12)
    # tripod A landed on the 2 cm the height reply said, B is just lifting off the floor
    feet = touchdown.feet
    assert list(touchdown.swing) == [False, True] * 3
    assert feet[[0, 2, 4], 2] - feet[[1, 3, 5], 2] == pytest.approx(np.full(3, TERRAIN_Z), abs=1e-4)
    assert wait_until(lambda: side.status and side.status[-1].bus_time >= k * DT - 1e-9, 3.0)
    status = side.status[-1]
    assert status.state == "walking"
    assert status.details["measured_landings"] == 3  # tripod A's
    assert status.details["blind_landings"] == status.details["flat_landings"] == 0
    assert status.counters.get("sync_timeouts", 0) == 0
    assert planner.poll() is None
    planner.terminate()
    assert planner.wait(10) == 0  # clean shutdown on SIGTERM


def test_a_blind_foothold_is_never_silent(planner, bus) -> None:
    """No height known: the planner steps on the declared-flat start ground (counted flat),
    then holds rather than step blind, and says so: control/feet in state "holding" with all
    six feet down, blind_holds in its status, no blind landing."""
    side = Bench(bus)
    side.known = False
    assert wait_until(lambda: "planner" in bus["sim"].alive, 20.0), "planner did not start"
    warm = side.warm_up(0.0)
    side.fixes = False  # the bench's fixes never move: the walk is the planner's own estimate
    held = None
    for k in range(warm + 1, warm + 400):
        out = side.tick(k, 0.1)
        assert out is not None and out.tick == k, f"tick {k} not answered"
        assert not np.any(out.footing[out.swing] == m.BLIND)  # never a swing toward one
        if out.state == "holding":
            held = out
            break
    assert held is not None, "the planner never held"
    assert not held.swing.any() and held.step_frequency_hz == 0.0
    radius = CFG.gait.flat_start_radius_m
    last = side.requests[-1]  # the held step's: a foothold beyond the declared-flat ground
    assert np.max(np.hypot(*last.world_xy.T)) > radius
    for j in range(k + 1, k + 5):  # the same command: it stays held
        assert side.tick(j, 0.1).state == "holding"
    assert wait_until(lambda: side.status and side.status[-1].bus_time >= j * DT - 1e-9, 3.0)
    details = side.status[-1].details
    assert details["blind_holds"] == 1 and details["blind_landings"] == 0
    assert details["flat_landings"] > 0 and details["measured_landings"] == 0


def test_planner_has_a_help_text() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "services.planner", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    )
    assert "paper sec. 3.1" in out.stdout


def test_no_command_means_standing_still(planner, bus) -> None:
    """Only the clock and sensors, no guidance message at all: stale = zero command."""
    side = Bench(bus)
    assert wait_until(lambda: "planner" in bus["sim"].alive, 20.0), "planner did not start"
    bus["guidance"].stop()  # its liveliness token goes: the planner must not wait for it
    assert wait_until(lambda: "guidance" not in bus["sim"].alive, 5.0)
    k = side.warm_up(None)
    t0 = time.monotonic()
    for j in range(k + 1, k + 20):
        out = side.tick(j, None)
        assert out is not None and out.tick == j
        assert out.state == "standing" and not out.swing.any()
    assert time.monotonic() - t0 < CFG.timing.sync_timeout_s  # a single wait would last that
    assert math.isclose(out.body_pose[2], H)


def test_after_a_sim_restart_the_planner_takes_the_new_fixes(planner, bus) -> None:
    """Defect 8: a restarted sim's fixes start again at 0 s; the planner ignored them for as
    long as the old sim had run. Now its clock going back starts a new epoch: a fresh pose
    from the new fixes."""
    side = Bench(bus)
    assert wait_until(lambda: "planner" in bus["sim"].alive, 20.0), "planner did not start"
    for j in range(side.warm_up(0.0) + 1, 150):  # 3 s of the first sim
        out = side.tick(j, 0.0)
    assert out.body_pose[:2] == pytest.approx([0.0, 0.0], abs=1e-6)
    side.position = np.array([1.0, 0.5, H])  # the new sim starts the robot elsewhere
    side.feet.forget_after(-DT)  # the bench's own view of the old epoch (it has no clock)
    for k in range(40):  # 0.8 s: the fixes of INITIAL_AVERAGE_S and then some
        out = side.tick(k, 0.0)
        assert out is not None and out.tick == k, f"tick {k} of the new epoch not answered"
    assert out.state == "standing"
    assert out.body_pose[:2] == pytest.approx([1.0, 0.5], abs=1e-3)
