"""The robot config: defaults load, and every kind of bad value is named with its key."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from hexapod.config import docs_markdown
from shared import keys
from shared.config import (
    DEFAULT_CONFIG_PATH,
    ConfigError,
    GuidanceGains,
    RobotConfig,
    as_dict,
    config_from_text,
    default_yaml,
    describe,
    from_dict,
    is_run_config,
    load_config,
    resolve_run_config,
    write_run_config,
)
from shared.keys import RobotIdError
from shared.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def test_shipped_config_is_the_schema_default() -> None:
    assert load_config(DEFAULT_CONFIG_PATH) == RobotConfig()
    assert DEFAULT_CONFIG_PATH.read_text() == default_yaml()


def test_config_docs_are_current() -> None:
    assert (ROOT / "docs" / "config.md").read_text() == docs_markdown()


# (dotted key, bad value, words the error must contain)
BAD_VALUES = [
    ("leg.femur_m", -0.1, ["leg.femur_m", "out of range", "m"]),
    ("gait.step_size_m", "big", ["gait.step_size_m", "expected a number"]),
    ("camera.width_px", 424.5, ["camera.width_px", "integer"]),
    ("body.hip_x_m", [0.1, 0.2], ["body.hip_x_m", "list of 6"]),
    ("timing.control_rate_hz", float("nan"), ["timing.control_rate_hz", "out of range"]),
    ("guidance.walk_mode", "fly", ["guidance.walk_mode", "crab", "turn"]),
    ("camera.fill_holes", 1, ["camera.fill_holes", "true or false"]),
    ("gait.body_height_m", 0.35, ["gait.body_height_m", "femur_m + tibia_m"]),
    ("timing.mode_period_s", 0.06, ["timing.mode_period_s", "half", "max_age_joints_s"]),
]


@pytest.mark.parametrize(("key", "value", "words"), BAD_VALUES)
def test_bad_value_names_key_and_range(key: str, value: object, words: list[str]) -> None:
    data = as_dict(RobotConfig())
    section, name = key.split(".")
    data[section][name] = value
    with pytest.raises(ConfigError) as err:
        from_dict(data)
    for w in words:
        assert w in str(err.value)


def test_missing_and_unknown_keys_are_named(tmp_path: Path) -> None:
    data = as_dict(RobotConfig())
    del data["gait"]["step_height_m"]
    with pytest.raises(ConfigError, match=r"missing key gait\.step_height_m"):
        from_dict(data)
    data = as_dict(RobotConfig())
    data["tilt"]["kd"] = 1.0
    with pytest.raises(ConfigError, match=r"unknown key tilt\.kd"):
        from_dict(data)
    bad = tmp_path / "robot.yaml"
    bad.write_text("leg: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)


def test_overrides_apply_and_are_checked() -> None:
    cfg = load_config(overrides={"gait.step_size_m": 0.08})
    assert cfg.gait.step_size_m == 0.08
    with pytest.raises(ConfigError, match=r"gait\.nope"):
        load_config(overrides={"gait.nope": 1})
    with pytest.raises(ConfigError, match=r"gait\.step_size_m"):
        load_config(overrides={"gait.step_size_m": 5.0})


def test_yaml_roundtrip_of_defaults() -> None:
    assert from_dict(yaml.safe_load(default_yaml())) == RobotConfig()


# (robot name, why it is refused)
BAD_NAMES = [("", "empty"), ("*", "a wildcard"), ("a/b", "two segments"), ("x" * 33, "too long"),
             ("$*", "a wildcard"), (7, "not a string")]  # fmt: skip


@pytest.mark.parametrize(("name", "why"), BAD_NAMES)
def test_robot_name_is_one_plain_key_segment(name: object, why: str) -> None:
    with pytest.raises(ConfigError, match=r": name: expected 1-32 characters of A-Z a-z 0-9"):
        load_config(overrides={"name": name})
    with pytest.raises(RobotIdError, match="robot id"):
        keys.key("clock", name)  # type: ignore[arg-type]


def test_error_quotes_a_bounded_value() -> None:
    with pytest.raises(ConfigError) as err:
        load_config(overrides={"name": ["x" * 1000] * 1000})
    assert len(str(err.value)) < 300


def test_config_file_error_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "robot.yaml"
    bad.write_text(default_yaml().replace("step_size_m: 0.1 ", "step_size_m: [0.1] "))
    with pytest.raises(ConfigError, match=rf"^config {bad}: gait\.step_size_m: expected a number"):
        load_config(bad)


LEAVES = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8)
TREES = st.recursive(
    LEAVES,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner),
    max_leaves=20,
)
DOTTED_KEYS = [row[0] for row in describe()]


@settings(deadline=None)  # a hang shows as a stuck test; load shares the cores
@given(st.sampled_from(["", *DOTTED_KEYS]), TREES)
def test_any_one_bad_value_is_a_config_error_at_most(key: str, value: Any) -> None:
    data = as_dict(RobotConfig())
    if key:
        *sections, name = key.split(".")
        node = data
        for s in sections:
            node = node[s]
        node[name] = value
    else:
        data = value
    try:
        from_dict(data)
    except ConfigError as exc:
        assert "\n" not in str(exc)


@settings(deadline=None)  # a hang shows as a stuck test; load shares the cores
@given(st.dictionaries(st.sampled_from(DOTTED_KEYS) | st.text(max_size=12), TREES, max_size=3))
def test_any_overrides_are_a_config_error_at_most(overrides: dict[str, Any]) -> None:
    try:
        load_config(overrides=overrides)
    except ConfigError as exc:
        assert "\n" not in str(exc)


@settings(deadline=None)  # a hang shows as a stuck test; load shares the cores
@given(st.text(max_size=300))
def test_any_config_text_is_a_config_error_at_most(text: str) -> None:
    try:
        config_from_text(text, "fuzz")
    except ConfigError as exc:
        assert "\n" not in str(exc)


def test_run_config_reads_back_equal_and_is_not_resolved_twice(tmp_path: Path) -> None:
    scenario = load_scenario("two-obstacles")  # config: {gait.body_height_m: 0.12}
    cfg = resolve_run_config(None, scenario, {"gait.body_height_m": 0.11, "sim.seed": 7})
    assert (cfg.gait.body_height_m, cfg.sim.seed) == (0.11, 7)  # --set after the scenario
    path = write_run_config(cfg, tmp_path / "config.yaml")
    assert is_run_config(path) and not is_run_config(DEFAULT_CONFIG_PATH)
    assert load_config(path) == cfg
    assert resolve_run_config(path, scenario) == cfg  # the scenario's 0.12 not applied again
    assert [p.name for p in tmp_path.iterdir()] == ["config.yaml"]  # no temporary left


def test_a_robot_file_given_by_hand_takes_the_scenarios_overrides(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    crab = dataclasses.replace(GuidanceGains(), walk_mode="crab")  # the course turns
    path.write_text(yaml.safe_dump(as_dict(RobotConfig(name="other", guidance=crab))))
    cfg = resolve_run_config(path, load_scenario("course"))
    assert (cfg.name, cfg.guidance.walk_mode) == ("other", "turn")
