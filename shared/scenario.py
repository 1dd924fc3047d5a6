"""Scenarios (`scenarios/<name>.yaml`): terrain, start pose, commands or waypoints, duration.

    name: step-up
    description: a 50 mm platform across the path
    duration_s: 30                # sim time of the run
    start: {x_m: 0, y_m: 0, yaw_deg: 0}
    config: {gait.step_size_m: 0.1}      # robot config overrides for this run (optional)
    terrain:                      # a flat floor at z = 0 is always there
      - {type: box, center_m: [0.6, 0, 0.025], size_m: [0.4, 1.0, 0.05], yaw_deg: 0}
      - {type: ramp, start_x_m: 0.5, length_m: 1.0, width_m: 1.5, angle_deg: 10, top_m: 0.5,
         y_m: 0, axis: x}         # rises along +x (axis x) or +y (axis y), then a flat top
      - {type: rubble, seed: 3, count: 30, area_m: [[0.4, -0.4], [2.0, 0.4]],
         size_m: [0.05, 0.12], height_m: [0.01, 0.04]}
      - {type: heightfield, origin_m: [x, y], cell_m: 0.02, heights_m: [[...], ...]}
    commands:                     # timed motion commands (guidance script mode)
      - {t_s: 0, speed_mps: 0.1, crab_deg: 0, yaw_rate_dps: 0}
    waypoints: [[0, 0], [2, 0]]   # or a mission: world x y in m (guidance waypoint mode)
    final_heading_deg: 90         # with waypoints (optional): turn in place to this world
                                  # yaw (counter-clockwise from east) at the last waypoint
    events:                       # sensor faults the sim injects
      - {t_s: 10, type: lps_dropout, duration_s: 3}

Exactly one of `commands` and `waypoints` is given. A scenario file is untrusted input
(`shared.safeyaml`); `parse` checks every field by type and range (finite numbers, positive
sizes, the fields of each terrain type and event as `TERRAIN_FIELDS` and `EVENT_FIELDS` list
them, unknown keys refused) and fills in the defaults, so the sim reads checked entries only.
`name` is a plain file-name stem (`NAME_PATTERN`). The `config` overrides are checked against
the robot config where they are applied (`load_config`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from shared.safeyaml import YamlError, key_name, load_yaml, load_yaml_file, short_repr

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
TERRAIN_TYPES = ("box", "ramp", "rubble", "heightfield")
EVENT_TYPES = ("lps_dropout", "imu_dropout", "depth_dropout")
RAMP_AXES = ("x", "y", "-x", "-y")
# A scenario name is a plain file-name stem: it names temp dirs and log metadata.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
POSITION_LIMIT_M = 1000.0  # m: any world coordinate of a scenario
SIZE_LIMIT_M = 100.0  # m: any terrain dimension
MAX_DURATION_S = 86400.0  # s: one day of sim time
MAX_RUBBLE_COUNT = 10000  # boxes of one rubble entry
MAX_SPEED_MPS = 10.0  # m/s: a scripted speed (the planner clamps to gait.max_speed_mps)
MAX_YAW_RATE_DPS = 3600.0  # deg/s: a scripted yaw rate (clamped likewise)


class ScenarioError(ValueError):
    """A scenario file that does not match the format above."""


@dataclass(frozen=True)
class Command:
    t_s: float
    speed_mps: float
    crab_deg: float
    yaw_rate_dps: float


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    start: dict[str, float]
    config: dict[str, Any]
    terrain: list[dict[str, Any]]
    commands: list[Command] = field(default_factory=list)
    waypoints: list[list[float]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    final_heading_deg: float | None = None  # deg, world yaw at the last waypoint (a mission)

    def command_at(self, t: float) -> Command | None:
        """The scripted command in force at sim time `t` (None before the first)."""
        current = None
        for c in self.commands:
            if c.t_s <= t:
                current = c
        return current


# --- value checks: each takes (value, where) and returns the value normalised --------------

Check = Callable[[Any, str], Any]


def number(lo: float, hi: float, *, above: bool = False) -> Check:
    """A finite number in [lo, hi] (in (lo, hi] with `above`), as a float."""
    rng = f"{'(' if above else '['}{lo:g}, {hi:g}]"

    def check(v: Any, where: str) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ScenarioError(f"{where}: expected a number in {rng}, got {short_repr(v)}")
        if not (math.isfinite(v) and (v > lo if above else v >= lo) and v <= hi):
            raise ScenarioError(f"{where}: {short_repr(v)} is out of range {rng}")
        return float(v)

    return check


def integer(lo: int, hi: int) -> Check:
    def check(v: Any, where: str) -> int:
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ScenarioError(
                f"{where}: expected an integer in [{lo}, {hi}], got {short_repr(v)}"
            )
        return v

    return check


def vector(n: int, item: Check) -> Check:
    """A list of `n` values, each checked by `item`."""

    def check(v: Any, where: str) -> list[Any]:
        if not isinstance(v, list) or len(v) != n:
            raise ScenarioError(f"{where}: expected a list of {n}, got {short_repr(v)}")
        return [item(x, f"{where}[{i}]") for i, x in enumerate(v)]

    return check


def choice(options: tuple[str, ...]) -> Check:
    def check(v: Any, where: str) -> str:
        if v not in options or not isinstance(v, str):
            raise ScenarioError(f"{where}: expected one of {list(options)}, got {short_repr(v)}")
        return v

    return check


def text(v: Any, where: str) -> str:
    if not isinstance(v, str):
        raise ScenarioError(f"{where}: expected a string, got {short_repr(v)}")
    return v


def ordered(item: Check) -> Check:
    """A [lo, hi] pair with lo <= hi."""
    pair = vector(2, item)

    def check(v: Any, where: str) -> list[Any]:
        lo, hi = pair(v, where)
        if lo > hi:
            raise ScenarioError(f"{where}: expected [low, high], got {short_repr(v)}")
        return [lo, hi]

    return check


POSITION = number(-POSITION_LIMIT_M, POSITION_LIMIT_M)
SIZE = number(0.0, SIZE_LIMIT_M, above=True)
ANGLE = number(-360.0, 360.0)


def _heights(v: Any, where: str) -> list[list[float]]:
    """A heightfield: at least 2 x 2 samples, rows of equal length."""
    if not isinstance(v, list) or len(v) < 2 or not isinstance(v[0], list) or len(v[0]) < 2:
        raise ScenarioError(f"{where}: expected at least 2 rows of 2 heights")
    return [vector(len(v[0]), POSITION)(row, f"{where}[{j}]") for j, row in enumerate(v)]


def _area(v: Any, where: str) -> list[list[float]]:
    """A rectangle [[x0, y0], [x1, y1]] with x0 <= x1 and y0 <= y1."""
    (x0, y0), (x1, y1) = vector(2, vector(2, POSITION))(v, where)
    if x0 > x1 or y0 > y1:
        raise ScenarioError(f"{where}: expected [[x0, y0], [x1, y1]] with x0 <= x1, y0 <= y1")
    return [[x0, y0], [x1, y1]]


REQUIRED = object()  # a field without a default

# Per terrain type: field -> (check, default or REQUIRED); `services/sim/terrain.py` reads them.
TERRAIN_FIELDS: dict[str, dict[str, tuple[Check, Any]]] = {
    "box": {
        "center_m": (vector(3, POSITION), REQUIRED),
        "size_m": (vector(3, SIZE), REQUIRED),
        "yaw_deg": (ANGLE, 0.0),
    },
    "ramp": {
        "axis": (choice(RAMP_AXES), "x"),
        "start_x_m": (POSITION, None),  # the start along the axis: start_x_m for x and -x
        "start_y_m": (POSITION, None),
        "x_m": (POSITION, None),  # the lateral centre: y_m for axis x, x_m for axis y
        "y_m": (POSITION, None),
        "length_m": (SIZE, REQUIRED),
        "width_m": (SIZE, REQUIRED),
        "angle_deg": (number(0.0, 89.0, above=True), REQUIRED),
        "top_m": (SIZE, REQUIRED),
    },
    "rubble": {
        "seed": (integer(0, 2**32 - 1), REQUIRED),
        "count": (integer(0, MAX_RUBBLE_COUNT), REQUIRED),
        "area_m": (_area, REQUIRED),
        "size_m": (ordered(SIZE), REQUIRED),
        "height_m": (ordered(SIZE), REQUIRED),
    },
    "heightfield": {
        "origin_m": (vector(2, POSITION), REQUIRED),
        "cell_m": (SIZE, REQUIRED),
        "heights_m": (_heights, REQUIRED),
    },
}
START_FIELDS: dict[str, tuple[Check, Any]] = {
    "x_m": (POSITION, 0.0),
    "y_m": (POSITION, 0.0),
    "yaw_deg": (ANGLE, 0.0),
}
COMMAND_FIELDS: dict[str, tuple[Check, Any]] = {
    "t_s": (number(0.0, MAX_DURATION_S), REQUIRED),
    "speed_mps": (number(-MAX_SPEED_MPS, MAX_SPEED_MPS), 0.0),
    "crab_deg": (ANGLE, 0.0),
    "yaw_rate_dps": (number(-MAX_YAW_RATE_DPS, MAX_YAW_RATE_DPS), 0.0),
}
EVENT_FIELDS: dict[str, tuple[Check, Any]] = {
    "t_s": (number(0.0, MAX_DURATION_S), REQUIRED),
    "type": (choice(EVENT_TYPES), REQUIRED),
    "duration_s": (number(0.0, MAX_DURATION_S), 0.0),
}


def record(v: Any, where: str, fields: dict[str, tuple[Check, Any]]) -> dict[str, Any]:
    """A mapping of exactly `fields` (defaults filled in, None defaults left out), checked."""
    if not isinstance(v, dict):
        raise ScenarioError(f"{where}: expected a mapping, got {short_repr(v)}")
    unknown = sorted(key_name(k) for k in v if k not in fields)
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]} (known: {', '.join(fields)})")
    out = {}
    for name, (check, default) in fields.items():
        if name in v:
            out[name] = check(v[name], f"{where}.{name}")
        elif default is REQUIRED:
            raise ScenarioError(f"{where}: missing key {name}")
        elif default is not None:
            out[name] = default
    return out


def mapping(fields: dict[str, tuple[Check, Any]]) -> Check:
    """The check of a `record` of `fields`."""
    return lambda v, where: record(v, where, fields)


def _ramp_keys(t: dict[str, Any], where: str) -> None:
    """The start key along the ramp's axis is given; the keys of the other axis are not."""
    along = t["axis"].lstrip("-")
    cross = "y" if along == "x" else "x"
    if f"start_{along}_m" not in t:
        raise ScenarioError(f"{where}: missing key start_{along}_m (axis {t['axis']})")
    for k in (f"start_{cross}_m", f"{along}_m"):
        if k in t:
            raise ScenarioError(f"{where}.{k}: not a key of a ramp along {t['axis']}")


def terrain_entry(v: Any, where: str) -> dict[str, Any]:
    """One checked terrain entry, its type first, defaults filled in."""
    if not isinstance(v, dict) or v.get("type") not in TERRAIN_TYPES:
        got = short_repr(v.get("type") if isinstance(v, dict) else v)
        raise ScenarioError(f"{where}.type: expected one of {list(TERRAIN_TYPES)}, got {got}")
    kind = v["type"]
    body = record({k: x for k, x in v.items() if k != "type"}, where, TERRAIN_FIELDS[kind])
    if kind == "ramp":
        _ramp_keys(body, where)
    return {"type": kind, **body}


def items(v: Any, where: str, item: Check) -> list[Any]:
    """An optional list (None or missing: empty), each entry checked by `item`."""
    if v is None:
        return []
    if not isinstance(v, list):
        raise ScenarioError(f"{where}: expected a list, got {short_repr(v)}")
    return [item(x, f"{where}[{i}]") for i, x in enumerate(v)]


def config_overrides(v: Any, where: str) -> dict[str, Any]:
    """Dotted robot config keys -> values; the robot config checks them when applied."""
    if v is None:
        return {}
    if not isinstance(v, dict) or not all(isinstance(k, str) for k in v):
        raise ScenarioError(f"{where}: expected a mapping of dotted config keys")
    return dict(v)


SCENARIO_KEYS = ("name", "description", "duration_s", "start", "config", "terrain", "commands",
                 "waypoints", "final_heading_deg", "events")  # fmt: skip


def _parse(data: Any) -> Scenario:
    """The Scenario of plain data; errors name the field, not the source."""
    if not isinstance(data, dict):
        raise ScenarioError(f"expected a mapping, got {short_repr(data)}")
    unknown = sorted(key_name(k) for k in data if k not in SCENARIO_KEYS)
    if unknown:
        raise ScenarioError(f"unknown key {unknown[0]} (known: {', '.join(sorted(SCENARIO_KEYS))})")
    if "name" not in data or "duration_s" not in data:
        raise ScenarioError(f"missing key {'name' if 'name' not in data else 'duration_s'}")
    name = text(data["name"], "name")
    if not NAME_PATTERN.fullmatch(name):
        raise ScenarioError(
            f"name: {short_repr(name)} is not a plain name ({NAME_PATTERN.pattern})"
        )
    duration = number(0.0, MAX_DURATION_S, above=True)(data["duration_s"], "duration_s")
    commands = [
        Command(**c) for c in items(data.get("commands"), "commands", mapping(COMMAND_FIELDS))
    ]
    waypoints = items(data.get("waypoints"), "waypoints", vector(2, POSITION))
    if bool(commands) == bool(waypoints):
        raise ScenarioError("give exactly one of commands and waypoints")
    final = final_heading(data, bool(waypoints))
    start = data.get("start")
    return Scenario(
        name=name,
        description=text(data.get("description", ""), "description"),
        duration_s=duration,
        start=record({} if start is None else start, "start", START_FIELDS),
        config=config_overrides(data.get("config"), "config"),
        terrain=items(data.get("terrain"), "terrain", terrain_entry),
        commands=sorted(commands, key=lambda c: c.t_s),
        waypoints=waypoints,
        events=items(data.get("events"), "events", mapping(EVENT_FIELDS)),
        final_heading_deg=final,
    )


def final_heading(data: dict[str, Any], has_waypoints: bool) -> float | None:
    """The optional `final_heading_deg` of a scenario or mission file (deg), waypoints only."""
    if data.get("final_heading_deg") is None:
        return None
    if not has_waypoints:
        raise ScenarioError("final_heading_deg: a mission's key, given without waypoints")
    return ANGLE(data["final_heading_deg"], "final_heading_deg")


def parse(data: Any, where: str = "scenario") -> Scenario:
    """A checked Scenario from plain data; a one-line ScenarioError naming `where` and the
    field for anything else."""
    try:
        return _parse(data)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def scenario_path(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p
    p = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not p.exists():
        names = ", ".join(sorted(x.stem for x in SCENARIO_DIR.glob("*.yaml")))
        raise ScenarioError(f"no scenario {short_repr(name_or_path)} (available: {names})")
    return p


def scenario_from_text(text: str, where: str) -> Scenario:
    """Check a scenario held as YAML text (e.g. a log's metadata), as untrusted input."""
    try:
        return parse(load_yaml(text, where), where)
    except YamlError as exc:
        raise ScenarioError(str(exc)) from None


def load_scenario(name_or_path: str) -> Scenario:
    """Load `scenarios/<name>.yaml` (or a path)."""
    path = scenario_path(name_or_path)
    try:
        data = load_yaml_file(path)
    except YamlError as exc:
        raise ScenarioError(f"scenario {exc}") from None
    return parse(data, f"scenario {path}")


MISSION_KEYS = ("waypoints", "final_heading_deg")


def load_mission(path: str | Path) -> tuple[list[list[float]], float | None]:
    """(waypoints (world x y, m), final heading (deg) or None) of a mission file:
    `waypoints: [[x, y], ...]` and optionally `final_heading_deg: 90`, the same form as a
    scenario's (`hexapod mission FILE`)."""
    try:
        data = load_yaml_file(path)
    except YamlError as exc:
        raise ScenarioError(f"mission {exc}") from None
    if not isinstance(data, dict) or "waypoints" not in data or set(data) - set(MISSION_KEYS):
        raise ScenarioError(
            f"mission {path}: expected a mapping of waypoints (and optionally final_heading_deg)"
        )
    try:
        waypoints = items(data["waypoints"], "waypoints", vector(2, POSITION))
        final = final_heading(data, True)
    except ScenarioError as exc:
        raise ScenarioError(f"mission {path}: {exc}") from None
    if not waypoints:
        raise ScenarioError(f"mission {path}: waypoints: expected at least one [x, y]")
    return waypoints, final
