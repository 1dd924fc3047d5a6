"""Acceptance runs of issue 3 (footholds and depth-camera height adaptation): `hexapod run
SCENARIO` as a user types it (`run_scenario`), the "done when" figures from the summary, and
from the MCAP log (hexapod.runlog.read_log) which surface each leg landed on at each of its
steps (paper Fig. 11-14)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_run_scenarios import SHARED_RUN, run_scenario

from hexapod.runlog import landings, read_log
from shared.config import load_config
from shared.scenario import load_scenario

pytestmark = pytest.mark.integration

FLOOR, PLATFORM, LOW_BOX, HIGH_BOX = 0.0, 0.05, 0.03, 0.06  # m, the scenarios' surfaces
STAIRS = (0.0, 0.04, 0.08, 0.12)  # m, the floor and the three steps of `stairs`


@dataclass(frozen=True)
class Step:
    """One landing: leg, which of that leg's swings (from 1), when, on what, how far off."""

    leg: int
    swing: int
    stamp: float
    terrain_m: float
    error_mm: float  # predicted foothold to the foot tip


def steps(record: Path, scenario: str) -> list[Step]:
    """Every swing's landing in time order (a swing the run cut short has none)."""
    log = read_log(record)
    cfg = load_config(overrides=load_scenario(scenario).config)  # the robot of the run
    landed, _ = landings(log, cfg)
    nth: dict[tuple[int, int], int] = {}
    count: dict[int, int] = {}
    for fh in log.get("control/footholds"):
        for leg in (int(x) for x in fh.legs):
            count[leg] = count.get(leg, 0) + 1
            nth[(fh.step_index, leg)] = count[leg]
    return [
        Step(
            x.leg,
            nth[(x.step_index, x.leg)],
            x.touchdown.stamp,
            round(x.touchdown.terrain_height, 4),
            1000 * float(np.hypot(*(x.predicted - x.tip[:2]))),
        )
        for x in landed
    ]


def surfaces(all_steps: list[Step], leg: int) -> list[float]:
    """The terrain under one leg's landings, swing after swing."""
    return [s.terrain_m for s in sorted(all_steps, key=lambda s: s.swing) if s.leg == leg]


def first_on(all_steps: list[Step], height: float) -> Step:
    return next(s for s in all_steps if s.terrain_m == height)


def check_terrain_run(s: dict[str, Any]) -> None:
    """The issue's figures for step-up, two-obstacles and step-down."""
    assert not s["fell"]
    assert s["missed_ticks"] == 0
    assert all(v == 0 for v in s["decode_errors"].values())
    h = s["terrain_height_error_mm"]
    assert h["n"] >= 40 and h["rms"] < 5.0 and h["max"] < 12.0, h
    assert s["swing_collisions"] == 0
    assert s["max_abs_roll_deg"] < 3.0 and s["max_abs_pitch_deg"] < 3.0
    assert s["swings_without_touchdown"] == 0


@SHARED_RUN
def test_flat_footholds_with_a_100_mm_step(
    scenario_runs: Callable[[str], dict[str, Any]],
) -> None:
    """Fig. 9-10: the predicted footholds against where the feet land, 0.1 m steps."""
    s = scenario_runs("flat-straight")
    f = s["foothold_error_mm"]
    assert f["n"] >= 50 and f["rms"] < 5.0 and f["max"] < 15.0, f
    assert s["swings_without_touchdown"] == 0


def test_step_up(tmp_path: Path) -> None:
    """Fig. 11-12: leg 6 (front left) steps onto the 50 mm platform at its third step, the
    first foot on it, where it was predicted; then every foot follows and stays up."""
    s = run_scenario(tmp_path, "step-up")
    check_terrain_run(s)
    all_steps = steps(s["_record"], "step-up")
    assert surfaces(all_steps, 6)[:3] == [FLOOR, FLOOR, PLATFORM]
    first = first_on(all_steps, PLATFORM)
    assert (first.leg, first.swing) == (6, 3)
    assert first.error_mm < 15.0
    for leg in range(1, 7):
        on = surfaces(all_steps, leg)
        up = on.index(PLATFORM)
        assert set(on[:up]) == {FLOOR} and set(on[up:]) == {PLATFORM}, (leg, on)


def test_two_obstacles(tmp_path: Path) -> None:
    """Fig. 13-14: the 60 mm box slightly right, the 30 mm box slightly left. Leg 6 (front
    left) steps onto the low box at its third step and leg 2 onto the high one at its
    fourth, each the first foot there; legs 1, 3 and 5 never leave the floor; leg 4 follows
    leg 6; every foot steps back down beyond the boxes."""
    s = run_scenario(tmp_path, "two-obstacles")
    check_terrain_run(s)
    all_steps = steps(s["_record"], "two-obstacles")
    assert surfaces(all_steps, 6)[:3] == [FLOOR, FLOOR, LOW_BOX]
    assert surfaces(all_steps, 2)[:4] == [FLOOR, FLOOR, FLOOR, HIGH_BOX]
    assert (first_on(all_steps, LOW_BOX).leg, first_on(all_steps, LOW_BOX).swing) == (6, 3)
    assert (first_on(all_steps, HIGH_BOX).leg, first_on(all_steps, HIGH_BOX).swing) == (2, 4)
    for leg in (1, 3, 5):
        assert set(surfaces(all_steps, leg)) == {FLOOR}, leg
    assert LOW_BOX in surfaces(all_steps, 4)
    for leg, box in ((2, HIGH_BOX), (4, LOW_BOX), (6, LOW_BOX)):
        on = surfaces(all_steps, leg)
        assert on[-1] == FLOOR and set(on) == {FLOOR, box}, (leg, on)


def test_step_down(tmp_path: Path) -> None:
    """Off the end of a 50 mm platform: leg 6 first, at its third step; each foot steps
    down once and stays on the floor (the start height kept until the step ends)."""
    s = run_scenario(tmp_path, "step-down")
    check_terrain_run(s)
    all_steps = steps(s["_record"], "step-down")
    first = first_on(all_steps, FLOOR)
    assert (first.leg, first.swing) == (6, 3)
    for leg in range(1, 7):
        on = surfaces(all_steps, leg)
        down = on.index(FLOOR)
        assert down >= 2 and set(on[:down]) == {PLATFORM} and set(on[down:]) == {FLOOR}


def test_rubble(tmp_path: Path) -> None:
    """Random boxes 10-40 mm high (seeded): no fall, swings raised over the boxes under their
    paths, the feet land where predicted (15 mm rms before the path check), the terrain
    heights within 8 mm rms."""
    s = run_scenario(tmp_path, "rubble")
    assert not s["fell"]
    assert s["missed_ticks"] == 0
    assert s["raised_swings"] > 0
    f = s["foothold_error_mm"]
    assert f["n"] >= 50 and f["rms"] < 8.0 and f["max"] < 30.0, f
    h = s["terrain_height_error_mm"]
    assert h["n"] >= 40 and h["rms"] < 8.0, h
    assert any(x.terrain_m > FLOOR for x in steps(s["_record"], "rubble"))  # it is rubble


def test_stairs(tmp_path: Path) -> None:
    """Three 40 mm steps up: every foot climbs them one by one, never back down, and ends on
    the top; the feet land where predicted; the body stays level."""
    s = run_scenario(tmp_path, "stairs")
    assert not s["fell"]
    assert s["missed_ticks"] == 0
    assert s["max_abs_roll_deg"] < 3.0 and s["max_abs_pitch_deg"] < 3.0
    f = s["foothold_error_mm"]
    assert f["n"] >= 60 and f["rms"] < 5.0 and f["max"] < 15.0, f
    h = s["terrain_height_error_mm"]
    assert h["n"] >= 40 and h["rms"] < 5.0, h
    all_steps = steps(s["_record"], "stairs")
    for leg in range(1, 7):
        on = surfaces(all_steps, leg)
        assert on == sorted(on) and on[-1] == STAIRS[-1], (leg, on)
        assert set(on) == set(STAIRS), (leg, on)
