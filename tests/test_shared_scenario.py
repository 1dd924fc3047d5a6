"""Scenarios as untrusted input: every field checked by type and range, each error naming the
entry and field; any data at all gives a Scenario or a ScenarioError, nothing else."""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from services.sim.terrain import build_terrain
from shared.scenario import (
    SCENARIO_DIR,
    ScenarioError,
    load_mission,
    load_scenario,
    parse,
    scenario_from_text,
)

GOOD: dict[str, Any] = {
    "name": "t",
    "duration_s": 10,
    "terrain": [
        {"type": "box", "center_m": [1, 0, 0.02], "size_m": [0.2, 0.2, 0.04]},
        {"type": "ramp", "axis": "y", "start_y_m": 0.5, "x_m": 1.0, "length_m": 1, "width_m": 1,
         "angle_deg": 10, "top_m": 0.1},
        {"type": "rubble", "seed": 3, "count": 4, "area_m": [[0, 0], [1, 1]],
         "size_m": [0.05, 0.1], "height_m": [0.01, 0.02]},
        {"type": "heightfield", "origin_m": [0, 0], "cell_m": 0.1, "heights_m": [[0, 0], [0, 0.1]]},
    ],
    "commands": [{"t_s": 0, "speed_mps": 0.1}],
    "events": [{"t_s": 1, "type": "lps_dropout", "duration_s": 2}],
}  # fmt: skip


def with_value(path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    """GOOD with the value at `path` (keys and list indices) replaced."""
    data = copy.deepcopy(GOOD)
    node = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return data


# (path to the bad value, the value, words the error must contain)
BAD_FIELDS = [
    (("name",), "/etc/passwd", ["name", "plain name"]),
    (("name",), "../x", ["name"]),
    (("name",), 3, ["name", "string"]),
    (("duration_s",), math.nan, ["duration_s"]),
    (("duration_s",), -1, ["duration_s", "out of range"]),
    (("duration_s",), "10", ["duration_s", "number"]),
    (("start",), [0, 0], ["start", "mapping"]),
    (("start",), {"x_m": math.inf}, ["start.x_m"]),
    (("start",), {"z_m": 1}, ["start", "unknown key z_m"]),
    (("terrain",), {"type": "box"}, ["terrain", "list"]),
    (("terrain", 0), "box", ["terrain[0].type"]),
    (("terrain", 0, "type"), "lava", ["terrain[0].type", "box"]),
    (("terrain", 0, "center_m"), [1, 0], ["terrain[0].center_m", "list of 3"]),
    (("terrain", 0, "size_m"), [0.2, -0.2, 0.04], ["terrain[0].size_m[1]", "out of range"]),
    (("terrain", 0, "yaw_deg"), math.nan, ["terrain[0].yaw_deg"]),
    (("terrain", 0, "colour"), "red", ["terrain[0]", "unknown key colour"]),
    (("terrain", 1, "axis"), "z", ["terrain[1].axis"]),
    (("terrain", 1, "start_y_m"), None, ["terrain[1].start_y_m"]),
    (("terrain", 1, "start_x_m"), 0.0, ["terrain[1].start_x_m", "not a key"]),
    (("terrain", 1, "angle_deg"), 90, ["terrain[1].angle_deg", "out of range"]),
    (("terrain", 1, "top_m"), 0, ["terrain[1].top_m"]),
    (("terrain", 2, "seed"), 1.5, ["terrain[2].seed", "integer"]),
    (("terrain", 2, "count"), 10**9, ["terrain[2].count"]),
    (("terrain", 2, "area_m"), [[1, 1], [0, 0]], ["terrain[2].area_m"]),
    (("terrain", 2, "size_m"), [0.1, 0.05], ["terrain[2].size_m", "low, high"]),
    (("terrain", 2, "height_m"), [0.01], ["terrain[2].height_m", "list of 2"]),
    (("terrain", 3, "heights_m"), [[0, 0]], ["terrain[3].heights_m", "2 rows"]),
    (("terrain", 3, "heights_m"), [[0, 0], [0]], ["terrain[3].heights_m[1]", "list of 2"]),
    (("terrain", 3, "heights_m"), [[0, 0], [0, math.nan]], ["terrain[3].heights_m[1][1]"]),
    (("terrain", 3, "cell_m"), 0, ["terrain[3].cell_m"]),
    (("commands", 0, "t_s"), -1, ["commands[0].t_s"]),
    (("commands", 0, "speed_mps"), math.inf, ["commands[0].speed_mps"]),
    (("commands", 0, "turbo"), True, ["commands[0]", "unknown key turbo"]),
    (("commands",), [{"speed_mps": 0.1}], ["commands[0]", "missing key t_s"]),
    (("events", 0, "type"), "meteor", ["events[0].type"]),
    (("events", 0, "duration_s"), -3, ["events[0].duration_s"]),
    (("events", 0), {"t_s": 1}, ["events[0]", "missing key type"]),
    (("config",), {1: 2}, ["config"]),
    (("config",), [1], ["config"]),
    (("description",), ["x"], ["description", "string"]),
]


@pytest.mark.parametrize(("path", "value", "words"), BAD_FIELDS)
def test_bad_field_is_named(path: tuple[Any, ...], value: Any, words: list[str]) -> None:
    with pytest.raises(ScenarioError) as err:
        parse(with_value(path, value), "s.yaml")
    message = str(err.value)
    assert message.startswith("s.yaml: ") and "\n" not in message
    for w in words:
        assert w in message


def test_good_scenario_fills_defaults_and_builds_its_terrain() -> None:
    s = parse(GOOD)
    assert s.terrain[0]["yaw_deg"] == 0.0 and s.events[0]["duration_s"] == 2.0
    assert s.start == {"x_m": 0.0, "y_m": 0.0, "yaw_deg": 0.0}
    terrain = build_terrain(s.terrain)
    assert len(terrain.boxes) == 1 + 1 + 4 and len(terrain.wedges) == 1 and terrain.fields


def test_shipped_scenarios_load() -> None:
    for path in sorted(SCENARIO_DIR.glob("*.yaml")):
        assert load_scenario(str(path)).name == path.stem


def test_scenario_file_error_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(with_value(("terrain", 0, "size_m"), "big")))
    with pytest.raises(ScenarioError, match=rf"^scenario {path}: terrain\[0\]\.size_m"):
        load_scenario(str(path))


LEAVES = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8)
KEYS = st.sampled_from(sorted({*GOOD, "type", "t_s", "center_m", "x_m", "axis", "seed"}))
TREES = st.recursive(
    LEAVES,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(KEYS | st.text(max_size=5), inner),
    max_leaves=20,
)


@settings(deadline=None)  # a hang shows as a stuck test; load shares the cores
@given(TREES)
def test_any_data_is_a_scenario_or_a_scenario_error(data: Any) -> None:
    try:
        parse(data)
    except ScenarioError as exc:
        assert "\n" not in str(exc)


def paths_of(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path to a value inside `node` (mapping keys and list indices)."""
    kids = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else ()
    )
    out = []
    for k, v in kids:
        out.append((*prefix, k))
        out += paths_of(v, (*prefix, k))
    return out


GOOD_PATHS = paths_of(GOOD)


@settings(deadline=None)  # a hang shows as a stuck test; load shares the cores
@given(st.sampled_from(GOOD_PATHS), TREES)
def test_any_one_bad_value_is_a_scenario_error_at_most(path: tuple[Any, ...], value: Any) -> None:
    try:
        s = parse(with_value(path, value))
    except ScenarioError:
        return
    build_terrain(s.terrain)  # what the checks let through, the sim can build


@settings(deadline=None)  # a hang shows as a stuck test; load shares the cores
@given(st.text(max_size=300))
def test_any_scenario_text_is_a_scenario_error_at_most(text: str) -> None:
    try:
        scenario_from_text(text, "fuzz")
    except ScenarioError as exc:
        assert "\n" not in str(exc)


def test_a_final_heading_goes_with_waypoints_only() -> None:
    base = {"name": "t", "duration_s": 5}
    mission = parse({**base, "waypoints": [[1, 0]], "final_heading_deg": 90})
    assert mission.final_heading_deg == 90.0
    assert parse({**base, "waypoints": [[1, 0]]}).final_heading_deg is None
    with pytest.raises(ScenarioError, match=r"final_heading_deg.*without waypoints"):
        parse({**base, "commands": [{"t_s": 0}], "final_heading_deg": 90})
    with pytest.raises(ScenarioError, match=r"final_heading_deg.*out of range"):
        parse({**base, "waypoints": [[1, 0]], "final_heading_deg": 400})


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("waypoints: [[1, 0], [1, 1]]\n", ([[1.0, 0.0], [1.0, 1.0]], None)),
        ("waypoints: [[1, 0]]\nfinal_heading_deg: -45\n", ([[1.0, 0.0]], -45.0)),
    ],
)
def test_mission_file_with_an_optional_final_heading(
    tmp_path: Path, text: str, expected: tuple[list[list[float]], float | None]
) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(text)
    assert load_mission(path) == expected


@pytest.mark.parametrize(
    "text",
    ["final_heading_deg: 10\n", "waypoints: [[1, 0]]\nfinal_heading_deg: nan\n",
     "waypoints: [[1, 0]]\nspeed: 1\n", "waypoints: []\n"],
)  # fmt: skip
def test_bad_mission_file_is_one_scenario_error(tmp_path: Path, text: str) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=re.escape(f"mission {path}")):
        load_mission(path)
