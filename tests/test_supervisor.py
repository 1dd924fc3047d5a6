"""The supervisor with tiny fake children (python -c scripts): who is restarted, who is not,
how the back-off grows and when it resets; `hexapod up` when every service gives up."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import ROOT, free_port

from hexapod import supervisor as sv
from hexapod.supervisor import Child, ChildState, Supervisor

# Quick crash or healthy run: the supervisor tells them apart by how long a child ran.
pytestmark = pytest.mark.wall_clock

SLEEP = "import time; time.sleep(60)"


def fake(sup: Supervisor, name: str, code: str, restart: bool = True) -> Child:
    child = Child(name, [sys.executable, "-c", code], restart)
    sup.children.append(child)
    return child


def settle(sup: Supervisor, cond, timeout_s: float = 10.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, [(c.name, c.state) for c in sup.children]
        sup.poll()
        time.sleep(0.02)


@pytest.fixture(params=["popen", "fork server"])
def sup(request: pytest.FixtureRequest, tmp_path) -> Supervisor:  # type: ignore[no-untyped-def]
    """Children started afresh, or forked from the pre-imported fork server (`hexapod run`)."""
    lines: list[str] = []
    forked = request.param == "fork server"  # it needs the log files: their paths cut off
    s = Supervisor(report=lambda t: lines.append(t.split("; log ")[0]), log_dir=tmp_path,
                   healthy_s=0.5, fork_server=forked)  # fmt: skip
    s.lines = lines  # type: ignore[attr-defined]
    yield s
    s.stop_all()


# (exit of the child, restart flag) -> the state it ends in, instead of a restart.
ENDINGS = [
    ("raise SystemExit(0)", False, ChildState.FINISHED),
    ("raise SystemExit(1)", False, ChildState.FAILED),
    ("import os; os.kill(os.getpid(), 9)", False, ChildState.FAILED),
    ("raise SystemExit(2)", False, ChildState.GAVE_UP),
    ("raise SystemExit(2)", True, ChildState.GAVE_UP),
]


@pytest.mark.parametrize(("code", "restart", "state"), ENDINGS)
def test_a_child_that_must_not_restart_is_not_restarted(
    sup: Supervisor, code: str, restart: bool, state: ChildState
) -> None:
    child = fake(sup, "x", code, restart)
    sup.start_all()
    settle(sup, lambda: child.state is not ChildState.RUNNING)
    assert child.state is state
    for _ in range(10):
        sup.poll()
        time.sleep(0.02)
    assert child.state is state and len(child.pids) == 1 and child.restarts == 0
    assert sup.ended(["x"])


def test_a_sigkilled_child_reports_the_signal(sup: Supervisor) -> None:
    child = fake(sup, "sim", SLEEP, restart=False)
    sup.start_all()
    os.kill(child.proc.pid, signal.SIGKILL)
    settle(sup, lambda: child.state is ChildState.FAILED)
    assert child.how() == "signal SIGKILL"
    assert sup.lines == [
        f"started sim (pid {child.pids[0]})",
        "sim died (signal SIGKILL); not restarted",
    ]


def test_gave_up_is_reported_once(sup: Supervisor) -> None:
    child = fake(sup, "planner", "raise SystemExit(2)")
    sup.start_all()
    settle(sup, lambda: child.state is ChildState.GAVE_UP)
    for _ in range(10):
        sup.poll()
    assert [ln for ln in sup.lines if "planner cannot start" in ln] == [
        "planner cannot start (exit code 2: a config or usage error); not restarted"
    ]


def test_exit_2_after_a_healthy_run_is_a_crash_and_restarts(sup: Supervisor) -> None:
    child = fake(sup, "x", "import time; time.sleep(0.7); raise SystemExit(2)")
    sup.start_all()
    settle(sup, lambda: child.restarts == 1)
    assert child.state in (ChildState.RESTARTING, ChildState.RUNNING)


def test_crashes_back_off_exponentially_up_to_a_cap() -> None:
    delays = [sv.restart_delay(n) for n in range(1, 10)]
    assert delays[0] == 0.0  # a killed service is back at once
    assert delays[1:5] == [sv.RESTART_BACKOFF_S * 2**i for i in range(4)]
    assert max(delays) == sv.RESTART_BACKOFF_MAX_S == delays[-1]


def test_back_off_grows_with_quick_crashes_and_resets_after_a_healthy_run(
    sup: Supervisor,
) -> None:
    crash = fake(sup, "crash", "raise SystemExit(1)")
    sup.start_all()
    settle(sup, lambda: crash.restarts >= 3)
    assert crash.crashes == 3
    assert crash.next_start - time.monotonic() > 0.5 * sv.restart_delay(3)
    # A child that ran healthy before each crash starts every series anew: restarted at once.
    steady = fake(sup, "steady", "import time; time.sleep(0.6); raise SystemExit(1)")
    sup.start(steady)
    settle(sup, lambda: steady.restarts >= 2, timeout_s=20)
    assert steady.crashes == 1


def test_up_exits_2_when_every_service_gives_up(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """An input every service rejects at start (the launcher checks the robot config itself,
    not the services' Zenoh config): each is reported once, `up` ends with exit 2."""
    bad = tmp_path / "zenoh.json5"
    bad.write_text("{ mode: 'nonsense' }")
    env = dict(os.environ, HEXAPOD_ZENOH_PORT=str(free_port()), HEXAPOD_ROBOT="giveup",
               ZENOH_CONFIG=str(bad))  # fmt: skip
    proc = subprocess.run(
        [sys.executable, "-m", "hexapod", "up", "--only", "tilt", "guidance", "--no-router"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr[-3000:]
    for name in ("tilt", "guidance"):
        assert proc.stderr.count(f"{name} cannot start") == 1, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr


BURN = (
    "import os, sys; sum(range(4_000_000)); print('burnt', sys.argv[1:], os.environ['BURN_ME'])"
    "; raise SystemExit(3)"
)


def test_a_forked_child_is_its_own_process_with_its_own_log_and_cpu(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Forked from the fork server: the child's argv, environment and output are its own, its
    exit code comes back, and once stopped the server is reaped, so the child's CPU counts in
    the supervisor's children (what `/usr/bin/time` and `bench chain` measure)."""
    import resource

    def children_cpu_s() -> float:
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        return usage.ru_utime + usage.ru_stime

    sup = Supervisor(env=dict(os.environ, BURN_ME="1"), report=lambda _: None,
                     log_dir=tmp_path, fork_server=True)  # fmt: skip
    child = Child("burn", [sys.executable, "-c", BURN, "a", "b"], restart=False)
    sup.children.append(child)
    cpu0 = children_cpu_s()
    sup.start_all()
    settle(sup, lambda: child.state is ChildState.FAILED)
    assert child.exit_code == 3 and child.pids[0] != os.getpid()
    assert (tmp_path / "burn.log").read_text() == "burnt ['a', 'b'] 1\n"
    told = Child("told", [sys.executable, "-c", "import sys; sys.exit('no pybullet')"], False)
    sup.children.append(told)
    sup.start(told)
    settle(sup, lambda: told.state is ChildState.FAILED)
    assert told.exit_code == 1 and (tmp_path / "told.log").read_text() == "no pybullet\n"
    sup.stop_all()
    assert children_cpu_s() - cpu0 > 0.05  # the child's sum, reaped through the server
