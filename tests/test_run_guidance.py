"""Acceptance runs of waypoint guidance and the level body (issue 4): `hexapod run SCENARIO` as
a user types it (`test_run_scenarios.run_scenario`); the checks are the issue's "done when"
figures, on the summary computed from the MCAP recording."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from test_run_scenarios import SQUARE_RUN, run_scenario

from hexapod.runlog import read_log

pytestmark = pytest.mark.integration

# Body roll and pitch with tilt on, the criterion: max under 2 deg.
MAX_TILT_DEG = 2.0


def check_mission(s: dict[str, Any]) -> None:
    """No fall, every tick answered, the whole mission done, and the robot standing on six
    feet at the end."""
    assert not s["fell"]
    assert s["missed_ticks"] == 0
    assert all(v == 0 for v in s["decode_errors"].values())
    assert s["waypoints_total"] > 0
    assert s["waypoints_reached"] == s["waypoints_total"], s["completion_time_s"]
    assert s["completion_time_s"] is not None
    # the mission's end settles on six feet at once (stopping, then standing), with no
    # tripod halt of gait.halt_hold_s before it
    log = read_log(s["_record"])
    done = next(p.stamp for p in log.get("guidance/progress") if p.done)
    after = [f for f in log.get("control/feet") if f.stamp > done + 0.05]  # read a tick late
    assert {f.state for f in after} == {"stopping", "standing"}
    assert after[-1].state == "standing" and not after[-1].swing.any()


@SQUARE_RUN
def test_waypoints_square_stays_on_the_track(scenario_runs: Callable[..., dict[str, Any]]) -> None:
    s = scenario_runs("waypoints-square")
    check_mission(s)
    cross = s["cross_track_error_m"]  # truth against guidance's own ground track
    assert cross["rms"] < 0.03 and cross["max"] < 0.08, cross


@pytest.mark.parametrize("scenario", ["ramp", "side-slope"])
def test_slopes_keep_the_body_level(tmp_path: Path, scenario: str) -> None:
    s = run_scenario(tmp_path, scenario)
    check_mission(s)
    tilt = s["body_tilt_deg"]
    assert tilt["roll"]["max"] < MAX_TILT_DEG and tilt["pitch"]["max"] < MAX_TILT_DEG, tilt


def test_lps_dropout_stops_at_once_and_completes_after(tmp_path: Path) -> None:
    s = run_scenario(tmp_path, "lps-dropout")
    check_mission(s)
    assert s["lps_dropouts"] == 1
    assert s["stopped_on_stale_s"] is not None and s["stopped_on_stale_s"] < 0.5
    assert s["drift_while_stale_m"] < 0.01  # and it stays where it stopped, blind


def test_course_over_obstacles_platform_and_ramp(tmp_path: Path) -> None:
    s = run_scenario(tmp_path, "course")
    check_mission(s)
