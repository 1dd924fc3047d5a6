"""The YAML loader for untrusted text: bombs, non-finite numbers and junk are one-line errors."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.safeyaml import (
    MAX_YAML_CHARS,
    YamlError,
    key_name,
    load_yaml,
    load_yaml_file,
    read_text_file,
    short_repr,
)

LOL = ", ".join(['"lol"'] * 9)
# Each level nine times the one before: ~400 bytes that expand to 9^9 strings.
BOMB = f"a: &a [{LOL}]\n" + "".join(
    f"{b}: &{b} [{', '.join([f'*{a}'] * 9)}]\n" for a, b in zip("abcdefgh", "bcdefghi", strict=True)
)

# (YAML text, words the error must contain)
BAD_TEXTS = [
    (BOMB, ["anchors"]),
    ("- *x", ["aliases"]),
    ("x: .nan", ["line 1", "finite"]),
    ("x: [1.0, -.inf]", ["line 1", "finite"]),
    ("a: 1\nx: 1.0e+999", ["line 2", "finite"]),
    ("1: 2", ["keys must be strings"]),
    ("? [1]\n: 2", ["keys must be strings", "sequence"]),
    ("<<: {a: 1}", ["keys must be strings"]),
    ("9" * 5000, ["too long"]),
    ("[" * 10000, ["nested deeper"]),
    ("a: !!python/object/apply:os.system [ls]", ["not valid YAML", "constructor"]),
    ("a: b: c", ["not valid YAML", "line 1"]),
    ("\x00\x01\x02", ["not valid YAML"]),
    ("a: [1, 2", ["not valid YAML"]),
    ("x" * (MAX_YAML_CHARS + 1), ["more than"]),
]


@pytest.mark.parametrize(("text", "words"), BAD_TEXTS)
def test_bad_text_is_one_line_naming_the_source(text: str, words: list[str]) -> None:
    t0 = time.monotonic()
    with pytest.raises(YamlError) as err:
        load_yaml(text, "bad.yaml")
    message = str(err.value)
    assert message.startswith("bad.yaml: ")
    assert "\n" not in message and len(message) < 300
    for w in words:
        assert w in message
    assert time.monotonic() - t0 < 5.0  # a hang, not a speed target


def test_plain_yaml_loads() -> None:
    assert load_yaml("a: [1, 2.5, x]\nb: {c: true}\n", "f") == {
        "a": [1, 2.5, "x"],
        "b": {"c": True},
    }
    assert load_yaml("", "f") is None


def test_short_repr_is_bounded() -> None:
    assert "..." in short_repr("x" * 1000, 40)
    assert len(short_repr("x" * 1000, 40)) <= 40
    assert len(short_repr(list(range(10**6)))) <= 80
    assert "bits" in short_repr(10**5000)
    assert short_repr({"a": 1}) == "{'a': 1}"


# (file content as bytes, words the error must contain)
BAD_FILES = [
    (b"\xff\xfe\x00garbage", ["not UTF-8"]),
    (b"x" * (MAX_YAML_CHARS + 1), ["larger than"]),
]


@pytest.mark.parametrize(("data", "words"), BAD_FILES)
def test_bad_file_names_the_file(tmp_path: Path, data: bytes, words: list[str]) -> None:
    path = tmp_path / "f.yaml"
    path.write_bytes(data)
    with pytest.raises(YamlError) as err:
        load_yaml_file(path)
    assert str(err.value).startswith(str(path))
    for w in words:
        assert w in str(err.value)


def test_missing_file_and_directory_are_named(tmp_path: Path) -> None:
    with pytest.raises(YamlError, match="no such file"):
        read_text_file(tmp_path / "nope.yaml")
    with pytest.raises(YamlError, match="is a directory"):
        read_text_file(tmp_path)


@settings(deadline=None)
@given(st.text(max_size=400))
def test_any_text_loads_or_raises_yaml_error(text: str) -> None:
    try:
        load_yaml(text, "fuzz")
    except YamlError as exc:
        assert "\n" not in str(exc)


def test_key_name_keeps_messages_on_one_line() -> None:
    assert key_name("gait") == "gait"
    assert key_name("a\nb") == "'a\\nb'"
    assert len(key_name("k" * 100)) <= 40
    assert key_name(3) == "3"
