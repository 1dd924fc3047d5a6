"""`hexapod config`: check a robot config file, print the defaults or the key reference."""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass
from typing import Any

from shared import keys
from shared.config import RobotConfig, default_yaml, describe, load_config
from shared.runtime import parse_overrides
from shared.scenario import Scenario, load_scenario


@dataclass(frozen=True)
class LaunchInputs:
    """What a launcher (`hexapod run`, `hexapod up`) passes to its services, checked."""

    scenario: Scenario
    overrides: dict[str, Any]  # the scenario's config overrides, then --set
    cfg: RobotConfig
    robot: str


def check_launch_inputs(config: str | None, sets: list[str], scenario: str) -> LaunchInputs:
    """Check the config, the overrides, the scenario and the robot id before any service
    starts; the first problem raises (ConfigError, ScenarioError or RobotIdError)."""
    loaded = load_scenario(scenario)
    overrides = {**loaded.config, **parse_overrides(sets)}
    cfg = load_config(config, overrides)
    robot = keys.robot_id(os.environ.get("HEXAPOD_ROBOT") or cfg.name)
    return LaunchInputs(loaded, overrides, cfg, robot)


def docs_markdown() -> str:
    rows = [
        "# Robot config reference",
        "",
        "Generated from `shared/config.py` (`make docs`). The file is `config/robot.yaml`;",
        "`hexapod config --check FILE` validates one. Every key states its unit.",
        "",
        "| key | type | default | range / unit | meaning |",
        "| --- | --- | --- | --- | --- |",
    ]
    rows += [f"| `{k}` | {t} | `{d}` | {r} | {doc} |" for k, t, d, r, doc in describe()]
    return "\n".join(rows) + "\n"


def cmd_config(args: argparse.Namespace) -> int:
    if args.docs:
        sys.stdout.write(docs_markdown())
        return 0
    if args.defaults:
        sys.stdout.write(default_yaml())
        return 0
    cfg = load_config(args.check)  # a ConfigError: one line and exit 2 (hexapod.cli)
    print(f"{args.check or 'config/robot.yaml'}: ok (robot {cfg.name})")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "config", help="check the robot config or print its reference", description=__doc__
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--check", metavar="FILE", help="validate FILE (default config/robot.yaml)")
    g.add_argument("--defaults", action="store_true", help="print the default config YAML")
    g.add_argument("--docs", action="store_true", help="print the key reference (Markdown)")
    p.set_defaults(func=cmd_config)
