"""`hexapod config --check` against the servos (hexapod/workspace.py): the cases as plain data,
each refused with its key and numbers; and the derived frequency cap."""

from __future__ import annotations

import dataclasses

import pytest

from hexapod import workspace
from hexapod.config import cmd_config
from hexapod.launch import add_config_args
from shared.config import RobotConfig, from_dict, load_config

ROBOTS = ("config/robot.yaml", "config/phantomx.yaml")  # the messages fit either robot
COARSE_DEG = 90.0  # crab angles 0, 90, 180: the tests' sweep (the default sweep is finer)

# (name, overrides {section: {key: value}}, pieces the message must hold; none: passes)
CASES = [
    ("default", {}, None),
    (
        "stance out of range",
        {"hardware": {"joint_offset_deg": [0.0] * 18}},
        ["hardware.joint_offset_deg[2] (leg 1 tibia): the stance needs -",
         "the servo reaches [-90.0, 90.0] deg"],
    ),
    (
        "narrow pulse range",
        {"hardware": {"servo_pulse_max_us": [2500.0, 1600.0, 2500.0] * 6}},
        ["hardware.joint_offset_deg[1] (leg 1 femur): the reach (highest) needs",
         "pulses 500-1600 us"],
    ),
    (
        "gait too fast",
        {"gait": {"max_step_frequency_hz": 1.5, "max_speed_mps": 0.3}},
        ["gait.max_step_frequency_hz: 1.5 Hz asks", "more than servo.max_speed_dps 354 deg/s",
         "steps of at most "],
    ),
    (
        "servo too slow",
        {"servo": {"max_speed_dps": 250.0}},
        ["gait.max_step_frequency_hz: 0.6 Hz asks", "servo.max_speed_dps 250 deg/s"],
    ),
]  # fmt: skip


def config(overrides: dict[str, dict[str, object]], robot: str = ROBOTS[0]) -> RobotConfig:
    data = dataclasses.asdict(load_config(robot))
    for section, values in overrides.items():
        data[section].update(values)
    return from_dict(data)


# Every case on the default robot; the PhantomX config passes as well.
RUNS = [(*c, ROBOTS[0]) for c in CASES] + [("default", {}, None, ROBOTS[1])]


@pytest.mark.parametrize(
    ("name", "overrides", "message", "robot"), RUNS, ids=[f"{c[0]}-{c[3]}" for c in RUNS]
)
def test_check_cases(name: str, overrides: dict, message: list[str] | None, robot: str) -> None:
    found = workspace.check(config(overrides, robot), COARSE_DEG)
    if message is None:
        assert found.errors == [], name
        assert found.peak_dps <= RobotConfig().servo.max_speed_dps
        return
    text = "\n".join(found.errors)
    for piece in message:
        assert piece in text, f"{name}: {piece!r} not in\n{text}"


def test_frequency_cap_follows_the_servo_speed() -> None:
    """Joint speeds grow with f at the full step: half the servo speed, half the cap."""
    fast = workspace.check(config({}), COARSE_DEG).frequency_cap_hz
    slow = workspace.check(config({"servo": {"max_speed_dps": 177.0}}), COARSE_DEG)
    assert RobotConfig().gait.max_step_frequency_hz <= fast
    assert slow.frequency_cap_hz == pytest.approx(fast / 2.0)


def test_cli_refuses_with_exit_2(tmp_path, capsys) -> None:
    import argparse

    p = argparse.ArgumentParser()
    add_config_args(p)
    args = p.parse_args(["--set", "servo.max_speed_dps=200"])
    args.docs = args.defaults = False
    args.resolve = None
    args.check = None
    assert cmd_config(args) == 2
    assert "servo.max_speed_dps 200 deg/s" in capsys.readouterr().err
