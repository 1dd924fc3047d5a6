"""Design point 4 as a user sees it: the same lockstep run twice gives the same result to the
bit, and `hexapod replay --verify` re-runs services on a recording with zero difference."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT
from test_run_scenarios import run_scenario

from hexapod.metrics import read_log

pytestmark = pytest.mark.integration


def record(tmp_path: Path, name: str, seconds: float) -> Path:
    """A flat-straight run of `seconds` recorded under tmp_path/name (`run_scenario`)."""
    (tmp_path / name).mkdir()
    return run_scenario(tmp_path / name, "flat-straight", "--duration", str(seconds))["_record"]


def test_two_runs_are_identical(tmp_path: Path) -> None:
    a, b = (read_log(record(tmp_path, name, 4.0)) for name in ("a", "b"))
    for key in ("cmd/joints", "control/feet", "truth/state", "height/reply"):
        xs, ys = a.get(key), b.get(key)
        assert len(xs) == len(ys) > 0, key
        field = {
            "cmd/joints": "position",
            "control/feet": "feet",
            "truth/state": "position",
            "height/reply": "height",
        }[key]
        for x, y in zip(xs, ys, strict=True):
            assert x.stamp == y.stamp
            assert np.array_equal(getattr(x, field), getattr(y, field)), f"{key} at {x.stamp}"


def test_replay_verify_planner_and_legs_reports_no_difference(tmp_path: Path) -> None:
    path = record(tmp_path, "run", 4.0)
    proc = subprocess.run(
        [sys.executable, "-m", "hexapod", "replay", str(path), "--verify", "planner", "legs"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "control/feet" in proc.stdout and "cmd/joints" in proc.stdout
