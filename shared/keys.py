"""The key space `hexapod/<robot>/...`: every key, its message type, who publishes it, who
subscribes and at what rate (design point 3). `docs/keys.md` is generated from this table
(`python -m shared.keys > docs/keys.md`; a test checks it is current).

Ground truth lives under `truth/`, which no controller subscribes to (design point 5).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from shared import messages as m
from shared.safeyaml import short_repr

PREFIX = "hexapod"
# A robot id is one segment of the key space: no '/', no wildcard ('*', '$*'), not empty.
ROBOT_ID_PATTERN = r"[A-Za-z0-9_-]{1,32}"
_ROBOT_ID = re.compile(ROBOT_ID_PATTERN)


class RobotIdError(ValueError):
    """A robot id that is not one plain segment of the key space."""


def robot_id(robot: object) -> str:
    """`robot` if it is a valid robot id (`ROBOT_ID_PATTERN`), else a RobotIdError."""
    if not isinstance(robot, str) or not _ROBOT_ID.fullmatch(robot):
        raise RobotIdError(f"robot id {short_repr(robot, 40)}: expected 1-32 of A-Z a-z 0-9 _ -")
    return robot


def _robot_prefix(robot: str) -> str:
    return f"{PREFIX}/{robot_id(robot)}"


@dataclass(frozen=True)
class KeySpec:
    suffix: str
    message: type[m.Message]
    publishers: tuple[str, ...]
    subscribers: tuple[str, ...]
    rate: str

    def expr(self, robot: str) -> str:
        return f"{_robot_prefix(robot)}/{self.suffix}"


_SENSOR_SOURCES = ("sim", "hw_gateway")
CLOCK_SOURCES = _SENSOR_SOURCES  # who publishes the clock; their keys are listed in its sources
_CONTROLLERS = ("guidance", "tilt", "planner", "legs", "height")

KEYS: dict[str, KeySpec] = {
    s.suffix: s
    for s in (
        KeySpec("clock", m.Clock, _SENSOR_SOURCES, _CONTROLLERS, "control rate (50 Hz)"),
        KeySpec(
            "sensors/imu",
            m.Imu,
            _SENSOR_SOURCES,
            ("guidance", "tilt", "planner", "height", "viz"),
            "control rate",
        ),
        KeySpec(
            "sensors/lps",
            m.LpsFix,
            _SENSOR_SOURCES,
            ("guidance", "planner", "height", "viz"),
            "8-16 Hz",
        ),
        KeySpec("sensors/joints", m.JointState, _SENSOR_SOURCES, ("viz",), "control rate"),
        KeySpec(
            "sensors/depth", m.DepthImage, _SENSOR_SOURCES, ("height", "viz"), "camera.rate_hz"
        ),
        KeySpec("cmd/joints", m.JointCommand, ("legs",), _SENSOR_SOURCES, "control rate"),
        KeySpec("control/motion", m.MotionCommand, ("guidance",), ("planner",), "control rate"),
        KeySpec("control/tilt", m.TiltCommand, ("tilt",), ("legs", "planner"), "control rate"),
        KeySpec(
            "control/feet",
            m.FootTargets,
            ("planner",),
            ("legs", "height", "guidance", "viz"),
            "control rate",
        ),
        KeySpec("control/footholds", m.Footholds, ("planner",), ("height", "viz"), "once per step"),
        KeySpec("height/reply", m.HeightReply, ("height",), ("planner",), "once per step"),
        KeySpec("mission", m.Mission, ("operator",), ("guidance",), "on demand"),
        KeySpec(
            "operator/command",
            m.OperatorCommand,
            ("operator",),
            ("guidance", "legs", *_SENSOR_SOURCES),
            "on demand",
        ),
        KeySpec(
            "control/mode",
            m.RobotMode,
            ("legs",),
            ("guidance", "planner", "tilt", *_SENSOR_SOURCES, "viz"),
            "on a change, with cmd/joints; else every timing.mode_period_s",
        ),
        KeySpec(
            "guidance/mission",
            m.Mission,
            ("guidance",),
            ("viz",),
            "when a mission starts: its track points, start first",
        ),
        KeySpec("guidance/progress", m.GuidanceProgress, ("guidance",), ("viz",), "control rate"),
        KeySpec(
            "status/*",
            m.ServiceStatus,
            ("every service",),
            ("hexapod up",),
            "1 Hz (20 Hz its first 2 s)",
        ),
        KeySpec("run", m.RunInfo, ("sim",), ("hexapod run",), "start and end of a run"),
        KeySpec("truth/state", m.TruthState, ("sim",), ("recorder",), "control rate"),
        KeySpec("truth/touchdown", m.TruthTouchdown, ("sim",), ("recorder",), "per touchdown"),
        KeySpec("truth/collision", m.TruthCollision, ("sim",), ("recorder",), "per contact"),
    )
}

ALIVE = "alive"  # liveliness tokens: hexapod/<robot>/alive/<service>
VIZ = "viz"  # Foxglove messages for the recorder: hexapod/<robot>/viz/<topic>, protobuf


def key(suffix: str, robot: str) -> str:
    """Full key expression of a known key suffix (raises KeyError for an unknown one)."""
    return KEYS[suffix].expr(robot)


def status_key(service: str, robot: str) -> str:
    return f"{_robot_prefix(robot)}/status/{service}"


def alive_key(service: str, robot: str) -> str:
    return f"{_robot_prefix(robot)}/{ALIVE}/{service}"


def viz_key(topic: str, robot: str) -> str:
    return f"{_robot_prefix(robot)}/{VIZ}/{topic}"


def spec_for(full_key: str, robot: str) -> KeySpec | None:
    """The spec of a full key expression (status keys match `status/*`)."""
    suffix = full_key.removeprefix(f"{_robot_prefix(robot)}/")
    if suffix.startswith("status/"):
        suffix = "status/*"
    return KEYS.get(suffix)


def markdown_table() -> str:
    rows = [
        "# Key space",
        "",
        "Generated from `shared/keys.py` (`python -m shared.keys > docs/keys.md`). Every key is",
        "`hexapod/<robot>/<key>`; every payload is msgpack of the message type, checked at decode.",
        "",
        "| key | message | publisher | subscribers | rate |",
        "| --- | --- | --- | --- | --- |",
    ]
    for s in KEYS.values():
        rows.append(
            f"| `{s.suffix}` | `{s.message.NAME}` | {', '.join(s.publishers)} | "
            f"{', '.join(s.subscribers)} | {s.rate} |"
        )
    rows.append(
        f"| `{ALIVE}/<service>` | liveliness token | every service | hexapod up, runtime"
        " | while alive |"
    )
    rows.append(
        f"| `{VIZ}/<topic>` | Foxglove protobuf (`foxglove.*` schema) | viz | recorder"
        " | control rate |"
    )
    rows.append("")
    rows.append("The recorder subscribes to `hexapod/<robot>/**` and logs everything.")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    print(markdown_table(), end="")
