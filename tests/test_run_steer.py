"""Acceptance runs of guidance as the paper steers (issue 13): the crab rule on a step met
while crabbing, and the default (turn) mode on the square, `hexapod run` as a user types it
(`test_run_scenarios.run_scenario`), with every robot config the project ships."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_run_scenarios import ROOT, near_deg, run_scenario

from hexapod.recording import Recording
from hexapod.runlog import read_log
from services.guidance.cover import RING_SIZE

pytestmark = pytest.mark.integration

CONFIGS = [
    pytest.param(path, id=path.stem)
    for path in (ROOT / "config" / "robot.yaml", ROOT / "config" / "phantomx.yaml")
    if path.exists()
]


def blind_once_walking(record: Path) -> list[tuple[int, int]]:
    """(step, leg) of each foothold the camera never measured, after the start-up: the steps
    before the robot walks (standing up, turning in place) and its first RING_SIZE steps of
    walking, in which the rear legs land where no kept snapshot looked yet (the height ring
    fills one snapshot per step; the start-up is BLIND's part)."""
    log = read_log(Recording(record))
    walks = next(c.stamp for c in log.get("control/motion") if c.speed > 0.0)
    walking = [r for r in log.get("height/reply") if r.stamp > walks]
    blind = []
    for r in walking[RING_SIZE:]:
        blind += [
            (r.step_index, int(leg)) for leg, ok in zip(r.legs, r.valid, strict=True) if not ok
        ]
    return blind


@pytest.mark.parametrize("config", CONFIGS)
@pytest.mark.parametrize(
    ("scenario", "crab"), [("crab-30-step-up", 30.0), ("crab-60-step-up", 60.0)]
)
def test_crab_onto_a_step_looks_where_it_walks(
    tmp_path: Path, config: Path, scenario: str, crab: float
) -> None:
    s = run_scenario(tmp_path, scenario, "--config", str(config))
    assert not s["fell"] and s["missed_ticks"] == 0
    assert near_deg(s["travel_direction_deg"], crab) < 3.0, s["travel_direction_deg"]
    assert s["yaw_change_deg"] > 5.0  # the body turned toward the walking direction
    assert s["crab_turns"] == 1
    feet = s["foothold_error_mm"]
    assert feet["rms"] < 5.0 and feet["max"] < 15.0, feet
    assert s["swing_collisions"] == 0
    assert s["max_abs_roll_deg"] < 3.0 and s["max_abs_pitch_deg"] < 3.0
    assert blind_once_walking(s["_record"]) == []


@pytest.mark.parametrize("config", CONFIGS)
def test_waypoints_square_in_the_default_mode(tmp_path: Path, config: Path) -> None:
    s = run_scenario(tmp_path, "waypoints-square", "--config", str(config))
    assert not s["fell"] and s["missed_ticks"] == 0
    assert s["waypoints_reached"] == s["waypoints_total"] == 4, s["completion_time_s"]
    assert s["cross_track_error_m"]["rms"] < 0.03, s["cross_track_error_m"]
