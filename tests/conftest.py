"""Test fixtures: an isolated bus (own hub port and robot id) for tests that start processes."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

from shared.runtime import BusOptions, Node

ROOT = Path(__file__).resolve().parent.parent

# `make fuzz` runs the property tests with HYPOTHESIS_PROFILE=fuzz: many more examples. CI
# (`CI` set) takes hypothesis' own "ci" profile: derandomized, so a gate run is repeatable and
# green stays green; a developer's `make test` explores new examples each run.
settings.register_profile("fuzz", max_examples=20_000, deadline=None)
default_profile = "ci" if os.environ.get("CI") else "default"
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", default_profile))

# Test modules, dearest first (by their longest test in `pytest --durations` of 0786c68 on two
# workers: guidance 57 s, steer 49, terrain 30, scenarios 10, determinism 8, ...): `make test`'s
# two xdist workers take tests in collection order, so the long runs start first and the short
# tests fill the end. Order only: no test depends on it.
DEAREST_FIRST = (
    "test_run_guidance.py",
    "test_run_steer.py",
    "test_run_terrain.py",
    "test_run_scenarios.py",
    "test_determinism.py",
    "test_recorder_bus.py",
    "test_run_recording.py",
    "test_replay_bus.py",
    "test_bad_files.py",
    "test_height_search.py",
    "test_up_supervision.py",
    "test_health.py",
    "test_config_check.py",
    "test_hw_marvelmind.py",
    "test_shared_config.py",
    "test_hw_gateway_integration.py",
    "test_hw_servo_link.py",
    "test_legs_core.py",
    "test_height_frames.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(DEAREST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: else as collected


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(cond: Callable[[], object], timeout_s: float = 5.0) -> bool:
    """Poll `cond` until it is true (True) or `timeout_s` passed (False)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.01)
    return False


def wait_port(port: int, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise TimeoutError(f"nothing listens on port {port}")


@pytest.fixture
def bus_env() -> Iterator[dict[str, str]]:
    """Environment for processes on a private bus: a fresh hub port and robot id; the hub
    (`hexapod router`) runs for the test's duration."""
    port = free_port()
    env = dict(
        os.environ,
        HEXAPOD_ZENOH_PORT=str(port),
        HEXAPOD_ROBOT=f"t{uuid.uuid4().hex[:8]}",
        PYTHONUNBUFFERED="1",
    )
    router = subprocess.Popen([sys.executable, "-m", "hexapod", "router"], env=env, cwd=ROOT)
    try:
        wait_port(port)
        yield env
    finally:
        router.terminate()
        router.wait(10)


@pytest.fixture
def node(bus_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Iterator[Node]:
    """A test-side node on the private bus (`bus_env`), for tests that play a service."""
    from recorder_support import bus_node

    for k in ("HEXAPOD_ZENOH_PORT", "HEXAPOD_ROBOT"):
        monkeypatch.setenv(k, bus_env[k])
    n = bus_node(bus_env["HEXAPOD_ROBOT"])
    yield n
    n.close()


@contextmanager
def running_nodes(
    bus_env: dict[str, str], monkeypatch: pytest.MonkeyPatch, names: tuple[str, ...]
) -> Iterator[dict[str, Node]]:
    """Test-side nodes named like the services they stand in for, running on the private bus
    (running declares their liveliness tokens: the services' lockstep waits follow them)."""
    from shared.config import RobotConfig

    for k in ("HEXAPOD_ZENOH_PORT", "HEXAPOD_ROBOT"):
        monkeypatch.setenv(k, bus_env[k])
    nodes = {name: Node(name, RobotConfig(), BusOptions.from_env()) for name in names}
    threads = [threading.Thread(target=n.run, daemon=True) for n in nodes.values()]
    for t in threads:
        t.start()
    try:
        yield nodes
    finally:
        for n in nodes.values():
            n.stop()
        for t in threads:
            t.join(10)


# The robots every scenario runs with: the default config and the rectangular PhantomX-like one
# (`--config`); tests that run both take ROBOTS as a parameter.
ROBOTS = tuple(str(ROOT / "config" / name) for name in ("robot.yaml", "phantomx.yaml"))


def robot_id(config: str) -> str:
    """`robot` / `phantomx`: a test id of a config path."""
    return Path(config).stem


# The shared runs recorded as a user's `hexapod run --record` leaves them, Foxglove channels
# and all (test_vizlog checks them); the others are --raw.
EXPORTED = {("flat-straight", ROBOTS[0])}


@pytest.fixture(scope="session")
def scenario_runs(
    tmp_path_factory: pytest.TempPathFactory,
) -> Callable[..., dict[str, Any]]:
    """`run_scenario` of a scenario as it is, with a robot config (default `config/robot.yaml`),
    once a session (an xdist worker): tests that check different figures of one run share it
    (the summary and its recording: read only). Such tests carry the same `xdist_group` mark, so
    one worker runs them all."""
    from test_run_scenarios import run_scenario

    runs: dict[tuple[str, str], dict[str, Any]] = {}

    def run(scenario: str, config: str = ROBOTS[0]) -> dict[str, Any]:
        key = (scenario, config)
        if key not in runs:
            tmp = tmp_path_factory.mktemp(f"{scenario}-{robot_id(config)}")
            export = key in EXPORTED
            runs[key] = run_scenario(tmp, scenario, "--config", config, export=export)
        return runs[key]

    return run
