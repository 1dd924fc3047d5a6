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
from conftest import ROBOTS, robot_id
from test_run_scenarios import SHARED_RUN, SHARED_RUN_PX, run_scenario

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


def steps(record: Path, scenario: str, config: str | None = None) -> list[Step]:
    """Every swing's landing in time order (a swing the run cut short has none); `config`: the
    robot config file of the run (default `config/robot.yaml`)."""
    log = read_log(record)
    cfg = load_config(config, overrides=load_scenario(scenario).config)  # the robot of the run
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


@pytest.mark.parametrize(
    "config",
    [
        pytest.param(ROBOTS[0], id="robot", marks=SHARED_RUN),
        pytest.param(ROBOTS[1], id="phantomx", marks=SHARED_RUN_PX),
    ],
)
def test_flat_footholds_with_a_100_mm_step(
    scenario_runs: Callable[..., dict[str, Any]], config: str
) -> None:
    """Fig. 9-10: the predicted footholds against where the feet land, 0.1 m steps."""
    s = scenario_runs("flat-straight", config)
    f = s["foothold_error_mm"]
    assert f["n"] >= 50 and f["rms"] < 5.0 and f["max"] < 15.0, f
    assert s["swings_without_touchdown"] == 0


def run_with(tmp_path: Path, scenario: str, config: str) -> tuple[dict[str, Any], list[Step]]:
    """A terrain run with a robot config: its summary, checked, and its landings."""
    s = run_scenario(tmp_path, scenario, "--config", config)
    check_terrain_run(s)
    return s, steps(s["_record"], scenario, config)


@pytest.mark.parametrize("config", ROBOTS, ids=robot_id)
def test_step_up(tmp_path: Path, config: str) -> None:
    """Fig. 11-12: leg 6 (front left) steps onto the 50 mm platform at its third step, where it
    was predicted; leg 1, ahead of it on either robot, is the first foot on, at its third
    step; then every foot follows and stays up."""
    _, all_steps = run_with(tmp_path, "step-up", config)
    assert surfaces(all_steps, 6)[:3] == [FLOOR, FLOOR, PLATFORM]
    leg6 = next(s for s in all_steps if s.leg == 6 and s.terrain_m == PLATFORM)
    assert leg6.error_mm < 15.0
    first = first_on(all_steps, PLATFORM)
    assert (first.leg, first.swing) == (1, 3)
    for leg in range(1, 7):
        on = surfaces(all_steps, leg)
        up = on.index(PLATFORM)
        assert set(on[:up]) == {FLOOR} and set(on[up:]) == {PLATFORM}, (leg, on)


# Per robot: (legs onto the 60 mm box, legs onto the 30 mm box, first foot on each as (leg,
# its swing)); every other leg stays on the floor. The hexagon's legs 2 and 3 share the right
# track, 5 and 6 the left, 1 and 4 the middle; the PhantomX's leg 2 has the right track to
# itself (1 and 3 share y -0.15), 4, 5 and 6 are under the wide low box.
TWO_OBSTACLES = {
    ROBOTS[0]: ({2, 3}, {5, 6}, (2, 3), (6, 3)),
    ROBOTS[1]: ({2}, {4, 5, 6}, (2, 4), (6, 3)),
}


# The default robot's two-obstacles run serves both of its tests (`scenario_runs`).
TWO_RUN = pytest.mark.xdist_group("two-obstacles")


@pytest.mark.parametrize(
    "config",
    [pytest.param(ROBOTS[0], id="robot", marks=TWO_RUN), pytest.param(ROBOTS[1], id="phantomx")],
)
def test_two_obstacles(scenario_runs: Callable[..., dict[str, Any]], config: str) -> None:
    """Fig. 13-14: the 60 mm box slightly right, the 30 mm box slightly left. Leg 2 is the
    first foot on the high one, leg 6 on the low one; the legs under neither never leave the
    floor; every foot on a box steps back down beyond it."""
    s = scenario_runs("two-obstacles", config)
    check_terrain_run(s)
    all_steps = steps(s["_record"], "two-obstacles", config)
    high, low, first_high, first_low = TWO_OBSTACLES[config]
    on_high = first_on(all_steps, HIGH_BOX)
    on_low = first_on(all_steps, LOW_BOX)
    assert (on_high.leg, on_high.swing) == first_high
    assert (on_low.leg, on_low.swing) == first_low
    for leg in range(1, 7):
        box = HIGH_BOX if leg in high else LOW_BOX if leg in low else None
        on = surfaces(all_steps, leg)
        assert set(on) == ({FLOOR, box} if box else {FLOOR}), (leg, on)
        assert on[-1] == FLOOR, (leg, on)


@TWO_RUN
def test_two_obstacles_as_fig_14(scenario_runs: Callable[..., dict[str, Any]]) -> None:
    """Fig. 14 as printed, with the default (the paper's) robot: leg 2 steps onto the higher
    obstacle first, leg 3 onto it two steps later (its second landing after leg 2's), and
    leg 1 keeps stepping on the floor."""
    all_steps = steps(scenario_runs("two-obstacles")["_record"], "two-obstacles")
    first = first_on(all_steps, HIGH_BOX)
    assert first.leg == 2
    leg3 = [s for s in all_steps if s.leg == 3 and s.stamp > first.stamp]
    assert [s.terrain_m for s in leg3[:2]] == [FLOOR, HIGH_BOX]
    assert set(surfaces(all_steps, 1)) == {FLOOR} and len(surfaces(all_steps, 1)) >= 8


@pytest.mark.parametrize("config", ROBOTS, ids=robot_id)
def test_step_down(tmp_path: Path, config: str) -> None:
    """Off the end of a 50 mm platform: leg 1 first, at its fourth step, and leg 6 at its
    fourth; each foot steps down once and stays on the floor (the start height kept until
    the step ends); the feet land where predicted. The PhantomX's leg 1 lands in the step's
    shadow, on its lower side (docs/decisions.md D33)."""
    s, all_steps = run_with(tmp_path, "step-down", config)
    f = s["foothold_error_mm"]
    assert f["n"] >= 50 and f["rms"] < 5.0 and f["max"] < 15.0, f
    first = first_on(all_steps, FLOOR)
    assert (first.leg, first.swing) == (1, 4)
    assert surfaces(all_steps, 6)[:4] == [PLATFORM, PLATFORM, PLATFORM, FLOOR]
    for leg in range(1, 7):
        on = surfaces(all_steps, leg)
        down = on.index(FLOOR)
        assert down >= 2 and set(on[:down]) == {PLATFORM} and set(on[down:]) == {FLOOR}


@pytest.mark.parametrize(
    ("config", "seed"),
    [
        pytest.param(config, seed, id=f"{robot_id(config)}-{seed}")
        for config in ROBOTS
        for seed in (1, 2, 3, 4)
    ],
)
def test_rubble(tmp_path: Path, config: str, seed: int) -> None:
    """Random boxes 10-40 mm high, sim seeds 1-4 with either robot: no fall, swings raised over
    the boxes under their paths and footholds moved off their edges, no swing touching a box,
    the feet land where predicted (15 mm rms before the path check), the terrain heights
    within 5 mm rms (7 mm before the edge rule: landings on box edges)."""
    s = run_scenario(tmp_path, "rubble", "--config", config, "--set", f"sim.seed={seed}")
    assert not s["fell"]
    assert s["missed_ticks"] == 0
    assert s["raised_swings"] > 0
    assert s["moved_footholds"]["count"] > 0
    assert s["swing_collisions"] == 0
    f = s["foothold_error_mm"]
    assert f["n"] >= 50 and f["rms"] < 8.0 and f["max"] < 30.0, f
    h = s["terrain_height_error_mm"]
    assert h["n"] >= 40 and h["rms"] < 5.0, h
    assert any(x.terrain_m > FLOOR for x in steps(s["_record"], "rubble", config))  # rubble


@pytest.mark.parametrize("config", ROBOTS, ids=robot_id)
def test_stairs(tmp_path: Path, config: str) -> None:
    """Three 40 mm steps up: every foot climbs them one by one, never back down, and ends on
    the top, no swing touching a riser; the feet land where predicted; the body stays level."""
    s = run_scenario(tmp_path, "stairs", "--config", config)
    assert not s["fell"]
    assert s["missed_ticks"] == 0
    assert s["swing_collisions"] == 0
    assert s["max_abs_roll_deg"] < 3.0 and s["max_abs_pitch_deg"] < 3.0
    f = s["foothold_error_mm"]
    assert f["n"] >= 60 and f["rms"] < 5.0 and f["max"] < 15.0, f
    h = s["terrain_height_error_mm"]
    assert h["n"] >= 40 and h["rms"] < 5.0, h
    all_steps = steps(s["_record"], "stairs", config)
    for leg in range(1, 7):
        on = surfaces(all_steps, leg)
        assert on == sorted(on) and on[-1] == STAIRS[-1], (leg, on)
        assert set(on) == set(STAIRS), (leg, on)
