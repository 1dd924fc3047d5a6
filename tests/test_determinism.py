"""Design point 4 as a user sees it: the same lockstep run twice gives the same result to the
bit, however loaded the machine (`determinism_support`), and `hexapod replay --verify` re-runs
services on a recording with zero difference."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import ROOT, free_port
from determinism_support import busy_loops, differences, freeze
from test_run_scenarios import run_scenario
from test_up_supervision import Watch

from hexapod.runlog import read_log

# Both tests read the one quiet run (`quiet_run`): one worker runs them.
pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("determinism")]


def record(tmp_path: Path, name: str, seconds: float, **run: Any) -> dict[str, Any]:
    """The summary of a flat-straight run of `seconds` recorded under tmp_path/name
    (`run_scenario`, which takes `run`); the recording's path under `_record`."""
    (tmp_path / name).mkdir()
    return run_scenario(tmp_path / name, "flat-straight", "--duration", str(seconds), **run)


@pytest.fixture(scope="module")
def quiet_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A 4 s flat-straight run on the machine as it is (`record`): the reference of the loaded
    run and the recording that replay verifies; read only."""
    return record(tmp_path_factory.mktemp("quiet"), "a", 4.0)


def test_two_runs_are_identical_even_under_load(
    quiet_run: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The second run under two busy loops on both cores and with the planner frozen for 1 s
    (SIGSTOP: still alive for the 2 s link lease), as a loaded machine starves a service:
    the same log and summary to the bit, no missed tick. Before (defect 9) the sim stepped on
    after timing.lockstep_timeout_s (0.5 s) without a command, the planner without inputs."""
    env = dict(os.environ, HEXAPOD_ZENOH_PORT=str(free_port()), HEXAPOD_ROBOT=f"det{os.getpid()}")
    for k in ("HEXAPOD_ZENOH_PORT", "HEXAPOD_ROBOT"):
        monkeypatch.setenv(k, env[k])
    watch = Watch(env["HEXAPOD_ROBOT"])

    def stall_the_planner() -> None:
        assert watch.wait(lambda: "planner" in watch.pids and watch.position is not None, 90)
        freeze(watch.pids["planner"], 1.0)

    try:
        with busy_loops(2):
            loaded = record(tmp_path, "b", 4.0, env=env, during=stall_the_planner)
    finally:
        watch.session.close()
    assert quiet_run["missed_ticks"] == loaded["missed_ticks"] == 0
    assert differences(quiet_run, loaded) == []
    a, b = read_log(quiet_run["_record"]), read_log(loaded["_record"])
    for key, field in KEY_FIELDS.items():
        xs, ys = a.get(key), b.get(key)
        assert len(xs) == len(ys) > 0, key
        for x, y in zip(xs, ys, strict=True):
            assert x.stamp == y.stamp
            assert np.array_equal(getattr(x, field), getattr(y, field)), f"{key} at {x.stamp}"


KEY_FIELDS = {
    "cmd/joints": "position",
    "control/feet": "feet",
    "truth/state": "position",
    "height/reply": "height",
}


def test_replay_verify_planner_and_legs_reports_no_difference(quiet_run: dict[str, Any]) -> None:
    path = quiet_run["_record"]
    proc = subprocess.run(
        [sys.executable, "-m", "hexapod", "replay", str(path), "--verify", "planner", "legs"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "control/feet" in proc.stdout and "cmd/joints" in proc.stdout
