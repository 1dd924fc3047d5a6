"""Acceptance runs: `hexapod run SCENARIO` as a user types it, every service its own process on
real Zenoh with pybullet physics; the checks are the issues' "done when" figures, on the
summary that is computed from the MCAP recording."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import ROBOTS, ROOT

pytestmark = pytest.mark.integration


def run_scenario(
    tmp_path: Path,
    scenario: str,
    *extra: str,
    env: dict[str, str] | None = None,
    during: Callable[[], None] | None = None,
    export: bool = False,
) -> dict[str, Any]:
    """`hexapod run` of a scenario (`env`: its environment; `during()` runs while it does), its
    summary with the recording's path under `_record`. `export`: the recording gets its Foxglove
    channels afterwards, as without `--raw` (the summary never reads them; they cost ~2.3 CPU-s
    per 20 s of sim, so only the run that test_vizlog checks them on makes them)."""
    summary = tmp_path / "summary.json"
    record = tmp_path / "run.mcap"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hexapod",
            "run",
            scenario,
            "--quiet",
            "--summary",
            str(summary),
            "--record",
            str(record),
            *(() if export else ("--raw",)),
            *extra,
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        if during is not None:
            during()
        _, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-4000:]
    out = json.loads(summary.read_text())
    out["_record"] = record
    return out


def near_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def check_walk(s: dict[str, Any], crab_deg: float) -> None:
    assert not s["fell"]
    assert s["missed_ticks"] == 0
    assert near_deg(s["travel_direction_deg"], crab_deg) < 5.0, s["travel_direction_deg"]
    assert s["max_abs_roll_deg"] < 3.0 and s["max_abs_pitch_deg"] < 3.0
    assert s["control_rate_hz"] >= 50.0
    assert all(v == 0 for v in s["decode_errors"].values())


# The flat-straight runs are test_run_terrain's foothold runs as well (`scenario_runs`).
SHARED_RUN = pytest.mark.xdist_group("flat-straight")
SHARED_RUN_PX = pytest.mark.xdist_group("flat-straight-phantomx")
# The default robot's waypoints-square (115 s of sim) serves test_run_guidance and test_run_steer.
SQUARE_RUN = pytest.mark.xdist_group("waypoints-square")
# (scenario, robot config, crab angle commanded, expected distance in m or None)
WALKS = [
    pytest.param("flat-straight", ROBOTS[0], 0.0, 2.0, id="flat-straight", marks=SHARED_RUN),
    pytest.param(
        "flat-straight", ROBOTS[1], 0.0, 2.0, id="flat-straight-phantomx", marks=SHARED_RUN_PX
    ),
    pytest.param("flat-crab-30", ROBOTS[0], 30.0, None, id="flat-crab-30"),
    pytest.param("flat-crab-90", ROBOTS[0], 90.0, None, id="flat-crab-90"),
]


@pytest.mark.parametrize(("scenario", "config", "crab", "distance"), WALKS)
def test_flat_walks(
    scenario_runs: Callable[..., dict[str, Any]],
    scenario: str,
    config: str,
    crab: float,
    distance: float | None,
) -> None:
    s = scenario_runs(scenario, config)
    check_walk(s, crab)
    assert s["blind_landings"] == 0  # measured or declared flat, or the step was held
    if crab == 0.0:  # the camera sees the way: nothing held
        assert s["blind_holds"] == 0 and s["landings"]["measured"] > 0
    if distance is not None:
        assert abs(s["distance_m"] - distance) < 0.25 * distance, s["distance_m"]
        assert s["body_height_error_mm"] < 10.0, s["body_height_error_mm"]
    assert s["processes"].keys() >= {
        "sim",
        "planner",
        "legs",
        "guidance",
        "tilt",
        "height",
        "recorder",
    }
