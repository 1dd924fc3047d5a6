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
    events:                       # sensor faults the sim injects
      - {t_s: 10, type: lps_dropout, duration_s: 3}

Exactly one of `commands` and `waypoints` is given.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
TERRAIN_TYPES = ("box", "ramp", "rubble", "heightfield")
EVENT_TYPES = ("lps_dropout", "imu_dropout", "depth_dropout")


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

    def command_at(self, t: float) -> Command | None:
        """The scripted command in force at sim time `t` (None before the first)."""
        current = None
        for c in self.commands:
            if c.t_s <= t:
                current = c
        return current


def _need(d: dict[str, Any], key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if key not in d:
        raise ScenarioError(f"{where}: missing key {key}")
    if not isinstance(d[key], kind):
        raise ScenarioError(f"{where}.{key}: expected {kind}, got {d[key]!r}")
    return d[key]


def parse(data: dict[str, Any], where: str = "scenario") -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: expected a mapping")
    known = {
        "name",
        "description",
        "duration_s",
        "start",
        "config",
        "terrain",
        "commands",
        "waypoints",
        "events",
    }
    unknown = sorted(set(data) - known)
    if unknown:
        raise ScenarioError(
            f"{where}: unknown key {unknown[0]} (known: {', '.join(sorted(known))})"
        )
    name = _need(data, "name", where, str)
    duration = float(_need(data, "duration_s", where, (int, float)))
    if duration <= 0:
        raise ScenarioError(f"{where}.duration_s: must be positive")
    terrain = data.get("terrain") or []
    for i, t in enumerate(terrain):
        if not isinstance(t, dict) or t.get("type") not in TERRAIN_TYPES:
            raise ScenarioError(f"{where}.terrain[{i}]: type must be one of {TERRAIN_TYPES}")
    commands = [
        Command(
            float(c["t_s"]),
            float(c.get("speed_mps", 0.0)),
            float(c.get("crab_deg", 0.0)),
            float(c.get("yaw_rate_dps", 0.0)),
        )
        for c in (data.get("commands") or [])
    ]
    waypoints = data.get("waypoints") or []
    if bool(commands) == bool(waypoints):
        raise ScenarioError(f"{where}: give exactly one of commands and waypoints")
    if any(not isinstance(w, list) or len(w) != 2 for w in waypoints):
        raise ScenarioError(f"{where}.waypoints: expected a list of [x, y] pairs")
    events = data.get("events") or []
    for i, e in enumerate(events):
        if not isinstance(e, dict) or e.get("type") not in EVENT_TYPES:
            raise ScenarioError(f"{where}.events[{i}]: type must be one of {EVENT_TYPES}")
    start = {"x_m": 0.0, "y_m": 0.0, "yaw_deg": 0.0, **(data.get("start") or {})}
    return Scenario(
        name=name,
        description=str(data.get("description", "")),
        duration_s=duration,
        start=start,
        config=dict(data.get("config") or {}),
        terrain=list(terrain),
        commands=sorted(commands, key=lambda c: c.t_s),
        waypoints=[[float(a), float(b)] for a, b in waypoints],
        events=list(events),
    )


def scenario_path(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p
    p = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not p.exists():
        names = ", ".join(sorted(x.stem for x in SCENARIO_DIR.glob("*.yaml")))
        raise ScenarioError(f"no scenario {name_or_path!r} (available: {names})")
    return p


def load_scenario(name_or_path: str) -> Scenario:
    """Load `scenarios/<name>.yaml` (or a path)."""
    path = scenario_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML: {exc}") from None
    return parse(data, str(path.name))
