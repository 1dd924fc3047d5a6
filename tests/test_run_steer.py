"""Acceptance runs of guidance as the paper steers (issue 13): the crab rule on a step met
while crabbing, and the default (turn) mode on the square, `hexapod run` as a user types it
(`test_run_scenarios.run_scenario`), with every robot config the project ships."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import ROBOTS, robot_id
from test_run_scenarios import SQUARE_RUN, near_deg, run_scenario

pytestmark = pytest.mark.integration


@pytest.mark.parametrize(
    ("scenario", "crab", "config"),
    [
        pytest.param(name, crab, config, id=f"{name}-{robot_id(config)}")
        for name, crab in (("crab-30-step-up", 30.0), ("crab-60-step-up", 60.0))
        for config in ROBOTS
    ],
)
def test_crab_onto_a_step_looks_where_it_walks(
    tmp_path: Path, config: str, scenario: str, crab: float
) -> None:
    s = run_scenario(tmp_path, scenario, "--config", config)
    assert not s["fell"] and s["missed_ticks"] == 0
    assert near_deg(s["travel_direction_deg"], crab) < 3.0, s["travel_direction_deg"]
    assert s["yaw_change_deg"] > 5.0  # the body turned toward the walking direction
    assert s["crab_turns"] == 1
    feet = s["foothold_error_mm"]
    assert feet["rms"] < 5.0 and feet["max"] < 15.0, feet
    assert s["swing_collisions"] == 0
    assert s["max_abs_roll_deg"] < 3.0 and s["max_abs_pitch_deg"] < 3.0
    assert s["blind_landings"] == 0, s["landings"]  # declared flat ones (the start) apart


@pytest.mark.parametrize(
    "config",
    [
        pytest.param(ROBOTS[0], id="robot", marks=SQUARE_RUN),
        pytest.param(ROBOTS[1], id="phantomx"),
    ],
)
def test_waypoints_square_in_the_default_mode(
    scenario_runs: Callable[..., dict[str, Any]], config: str
) -> None:
    """4/4 waypoints on track, every foothold measured (declared flat at the start): the
    turns in place at the corners land on ground the kept snapshots saw on the way in."""
    s = scenario_runs("waypoints-square", config)
    assert not s["fell"] and s["missed_ticks"] == 0
    assert s["waypoints_reached"] == s["waypoints_total"] == 4, s["completion_time_s"]
    assert s["cross_track_error_m"]["rms"] < 0.03, s["cross_track_error_m"]
    assert s["blind_landings"] == s["blind_holds"] == 0, s["landings"]
