"""`hexapod up` as a user runs it: SIGKILL one service after another; each is reported and
restarted within a second, the robot stands meanwhile and walks on after (height killed off
the declared-flat start ground, where a step waits for its reply); Ctrl-C stops all."""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from conftest import ROOT, free_port
from fuzz_bus import Watch as FuzzWatch
from fuzz_bus import throw

from hexapod.runlog import read_log
from shared import keys
from shared import messages as m
from shared.config import RobotConfig
from shared.runtime import BusOptions, zenoh_config

pytestmark = pytest.mark.integration

KILLED = ("planner", "legs", "guidance", "tilt", "height", "recorder", "sim")
STANDING_Z = 0.8  # of gait.body_height_m: the body stays up while a service is down
OFF_FLAT_M = RobotConfig().gait.flat_start_radius_m + 0.1  # m from the start (0, 0)


class Watch:
    """The test's own view of the bus: service pids from status, the true body position."""

    def __init__(self, robot: str) -> None:
        self.pids: dict[str, int] = {}
        self.states: dict[str, str] = {}
        self.decode_errors: dict[str, int] = {}
        self.position: np.ndarray | None = None
        self.lowest_z = np.inf
        config = zenoh_config("peer", BusOptions.from_env())
        # Opened before the run's router listens: retry the hub every 50-200 ms, not Zenoh's
        # 1-4 s back-off, which a run of a few seconds can finish within (nothing seen).
        config.insert_json5(
            "connect/retry", "{period_init_ms: 50, period_max_ms: 200, period_increase_factor: 2}"
        )
        self.session = zenoh.open(config)
        self.session.declare_subscriber(f"hexapod/{robot}/status/*", self._status)
        self.session.declare_subscriber(keys.key("truth/state", robot), self._truth)

    def _status(self, sample: zenoh.Sample) -> None:
        try:  # the fuzz puts junk on status keys too
            st = m.decode(m.ServiceStatus, sample.payload.to_bytes())
        except m.DecodeError:
            return
        if not str(sample.key_expr).endswith(f"/{st.service}"):
            return
        self.pids[st.service] = st.pid
        self.states[st.service] = st.state
        self.decode_errors[st.service] = st.counters.get("decode_errors", 0)

    def _truth(self, sample: zenoh.Sample) -> None:
        if not FuzzWatch.ours(sample):  # the sim's, not the fuzz's
            return
        self.position = m.decode(m.TruthState, sample.payload.to_bytes()).position
        self.lowest_z = min(self.lowest_z, float(self.position[2]))

    def wait(self, cond, timeout_s: float) -> bool:  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if cond():
                return True
            time.sleep(0.02)
        return False


@pytest.mark.wall_clock
def test_killed_services_restart_within_a_second(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    robot = f"up{os.getpid()}"
    env = dict(os.environ, HEXAPOD_ZENOH_PORT=str(free_port()), HEXAPOD_ROBOT=robot)
    for k in ("HEXAPOD_ZENOH_PORT", "HEXAPOD_ROBOT"):
        monkeypatch.setenv(k, env[k])
    up = subprocess.Popen(
        [sys.executable, "-m", "hexapod", "up", "--record", str(tmp_path / "up.mcap")],
        cwd=ROOT,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: list[tuple[float, str]] = []
    reader = threading.Thread(
        target=lambda: [lines.append((time.monotonic(), ln)) for ln in up.stderr], daemon=True
    )
    reader.start()
    watch = Watch(robot)
    try:
        assert watch.wait(lambda: len(watch.pids) >= 7 and watch.position is not None, 60), (
            f"services up: {sorted(watch.pids)}"
        )
        for name in KILLED:
            start = watch.position.copy()
            assert watch.wait(
                lambda s=start: np.linalg.norm(watch.position[:2] - s[:2]) > 0.02, 10
            ), f"the robot does not walk before killing {name}"
            if name == "height":  # off the declared-flat start: the planner holds meanwhile
                assert watch.wait(lambda: np.linalg.norm(watch.position[:2]) > OFF_FLAT_M, 15), (
                    "the robot does not walk off the declared-flat start ground"
                )
            old_pid = watch.pids[name]
            watch.lowest_z = np.inf
            t_kill = time.monotonic()
            os.kill(old_pid, signal.SIGKILL)
            pattern = re.compile(rf"restarted {name} \(pid (\d+)")
            assert watch.wait(lambda p=pattern: any(p.search(ln) for _, ln in lines), 5)
            t_restart = next(t for t, ln in lines if pattern.search(ln))
            assert t_restart - t_kill < 1.0, f"{name} restarted after {t_restart - t_kill:.2f} s"
            print(f"{name}: SIGKILL -> restarted in {1000 * (t_restart - t_kill):.0f} ms")
            assert any(f"{name} died" in ln for _, ln in lines)
            assert watch.wait(lambda n=name, o=old_pid: watch.pids.get(n) not in (None, o), 15), (
                f"{name} did not come back on the bus"
            )
            assert watch.lowest_z > STANDING_Z * RobotConfig().gait.body_height_m, (
                f"the body sank while {name} was down"
            )
            lines.clear()
        moved_from = watch.position.copy()
        assert watch.wait(lambda: np.linalg.norm(watch.position[:2] - moved_from[:2]) > 0.05, 15)
    finally:
        watch.session.close()
        up.send_signal(signal.SIGINT)
        assert up.wait(30) == 0
    assert (tmp_path / "up.mcap").stat().st_size > 0


def test_junk_on_every_key_is_counted_and_dropped(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Random bytes and valid messages of the wrong type on every key of the table: each
    subscriber counts them in `decode_errors`; then 2,000 generated payloads (`fuzz_bus`, the
    short version of `make fuzz`): no service dies, legs never publish a NaN or out-of-limit
    joint command, the robot walks on."""
    robot = f"junk{os.getpid()}"
    env = dict(os.environ, HEXAPOD_ZENOH_PORT=str(free_port()), HEXAPOD_ROBOT=robot)
    for k in ("HEXAPOD_ZENOH_PORT", "HEXAPOD_ROBOT"):
        monkeypatch.setenv(k, env[k])
    up = subprocess.Popen([sys.executable, "-m", "hexapod", "up", "--without", "viz",
                           "--record", str(tmp_path / "up.mcap")], cwd=ROOT, env=env,
                          stderr=subprocess.DEVNULL)  # fmt: skip
    watch = Watch(robot)
    try:
        assert watch.wait(lambda: len(watch.pids) >= 7 and watch.position is not None, 60)
        pids = dict(watch.pids)
        start = watch.position.copy()
        junk = [
            np.random.default_rng(1).bytes(40),
            m.RunInfo(
                stamp=0.0, scenario="x", event="x", ticks=0, missed_ticks=0, details={}
            ).encode(),
        ]
        controllers = {"guidance", "tilt", "planner", "legs", "height", "sim"}
        for suffix, spec in keys.KEYS.items():
            if "*" in suffix or suffix == "run" or not controllers & set(spec.subscribers):
                continue  # only keys a controller or the sim decodes
            for payload in junk:
                watch.session.put(keys.key(suffix, robot), payload)
        want = {s for spec in keys.KEYS.values() for s in spec.subscribers} & controllers
        errors = watch.decode_errors
        assert watch.wait(lambda: all(errors.get(s, 0) >= 2 for s in want), 10), errors
        commands = FuzzWatch(RobotConfig())
        subs = commands.attach(watch.session, robot)
        throw(watch.session, robot, 2000, seed=3, rate_hz=2000.0)
        assert watch.wait(lambda: commands.commands > 50, 10)
        for sub in subs:
            sub.undeclare()  # type: ignore[attr-defined]
        assert commands.bad_commands == []
        assert watch.wait(lambda: np.linalg.norm(watch.position[:2] - start[:2]) > 0.1, 20)
        assert watch.pids == pids, "a service restarted"
    finally:
        watch.session.close()
        up.send_signal(signal.SIGINT)
        assert up.wait(30) == 0


def test_run_stops_when_the_sim_is_killed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Defect 5: `hexapod run` restarted a SIGKILLed sim, spliced two runs into one log (its
    time went back to 0) and exited 0. Now it stops, names the sim and the signal, exits 1."""
    robot = f"simkill{os.getpid()}"
    env = dict(os.environ, HEXAPOD_ZENOH_PORT=str(free_port()), HEXAPOD_ROBOT=robot)
    for k in ("HEXAPOD_ZENOH_PORT", "HEXAPOD_ROBOT"):
        monkeypatch.setenv(k, env[k])
    record = tmp_path / "run.mcap"
    run = subprocess.Popen(
        [sys.executable, "-m", "hexapod", "run", "flat-straight", "--quiet", "--duration", "30",
         "--record", str(record)],
        cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    watch = Watch(robot)
    try:
        assert watch.wait(lambda: "sim" in watch.pids and watch.position is not None, 90)
        os.kill(watch.pids["sim"], signal.SIGKILL)
        _, err = run.communicate(timeout=60)
    finally:
        watch.session.close()
        if run.poll() is None:
            run.kill()
    assert run.returncode == 1, err[-3000:]
    assert re.search(r"sim failed \(signal SIGKILL\); log \S+sim\.log", err), err[-3000:]
    assert "restarted sim" not in err
    stamps = [c.stamp for c in read_log(record).get("clock")]
    assert stamps and all(b > a for a, b in itertools.pairwise(stamps))


def test_ctrl_c_of_up_stops_everything_without_a_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C in a terminal is SIGINT to its whole process group: `up`, and before, every
    service and the sim's depth worker, which died with a KeyboardInterrupt traceback."""
    robot = f"ctrlc{os.getpid()}"
    env = dict(os.environ, HEXAPOD_ZENOH_PORT=str(free_port()), HEXAPOD_ROBOT=robot)
    for k in ("HEXAPOD_ZENOH_PORT", "HEXAPOD_ROBOT"):
        monkeypatch.setenv(k, env[k])
    up = subprocess.Popen(
        [sys.executable, "-m", "hexapod", "up", "--only", "sim", "legs", "planner"],
        cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    watch = Watch(robot)
    try:
        assert watch.wait(lambda: watch.position is not None, 60), "the sim never ticked"
        os.killpg(up.pid, signal.SIGINT)  # what the terminal does on Ctrl-C
        _, err = up.communicate(timeout=30)
    finally:
        watch.session.close()
        if up.poll() is None:
            os.killpg(up.pid, signal.SIGKILL)
    assert up.returncode == 0, err[-3000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
    assert "stopping all services" in err
