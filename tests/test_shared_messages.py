"""Message codec: round trips, arrays as raw bytes, and a clear error for every malformation."""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path

import msgpack
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from shared import keys
from shared import messages as m

ROOT = Path(__file__).resolve().parent.parent


def sample(cls: type[m.Message]) -> m.Message:
    """A valid instance of any message type, built from its schema."""
    values = {}
    for f in dataclasses.fields(cls):
        meta = f.metadata
        if "dtype" in meta:
            shape = tuple(3 if n == -1 else n for n in meta["shape"])
            values[f.name] = np.ones(shape, dtype=meta["dtype"])
        else:
            tp = cls.__annotations__.get(f.name, "float")
            values[f.name] = {"float": 1.5, "int": 2, "bool": True, "str": "x"}.get(
                str(tp), {"a": 1}
            )
    return cls(**values)


@pytest.mark.parametrize("cls", m.ALL_MESSAGES, ids=lambda c: c.NAME)
def test_every_message_round_trips(cls: type[m.Message]) -> None:
    msg = sample(cls)
    back = m.decode(cls, msg.encode())
    for f in dataclasses.fields(cls):
        a, b = getattr(msg, f.name), getattr(back, f.name)
        assert np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b


def test_arrays_travel_as_bytes_with_dtype_and_shape() -> None:
    msg = m.JointCommand(stamp=0.0, tick=1, position=np.arange(18, dtype=float))
    raw = msgpack.unpackb(msg.encode())
    assert raw["position"]["dtype"] == "<f8" and raw["position"]["shape"] == [18]
    assert isinstance(raw["position"]["data"], bytes) and len(raw["position"]["data"]) == 144


def _mutate(payload: bytes, **changes: object) -> bytes:
    raw = msgpack.unpackb(payload)
    raw.update(changes)
    for k, v in list(raw.items()):
        if v is ...:
            del raw[k]
    return msgpack.packb(raw, use_bin_type=True)


GOOD = m.JointCommand(stamp=0.0, tick=1, position=np.zeros(18)).encode()
ARRAY = msgpack.unpackb(GOOD)["position"]
# (what is wrong, payload, words the error must contain)
MALFORMED = [
    ("not msgpack", b"\xc1\xc1\xc1", ["JointCommand", "not msgpack"]),
    ("not a map", msgpack.packb([1, 2]), ["expected a map"]),
    ("unknown field", _mutate(GOOD, extra=1), ["unknown field extra"]),
    ("missing field", _mutate(GOOD, tick=...), ["missing field tick"]),
    ("wrong scalar type", _mutate(GOOD, tick="1"), ["JointCommand.tick", "integer"]),
    ("bool is not an int", _mutate(GOOD, tick=True), ["JointCommand.tick"]),
    ("nan stamp", _mutate(GOOD, stamp=float("nan")), ["JointCommand.stamp", "not finite"]),
    ("wrong shape", _mutate(GOOD, position={**ARRAY, "shape": [17]}), ["shape [17]"]),
    ("wrong dtype", _mutate(GOOD, position={**ARRAY, "dtype": "<f4"}), ["dtype <f4"]),
    ("unhashable dtype", _mutate(GOOD, position={**ARRAY, "dtype": [1]}), ["unknown dtype"]),
    ("nonsense dtype", _mutate(GOOD, position={**ARRAY, "dtype": "zz9"}), ["unknown dtype"]),
    ("short data", _mutate(GOOD, position={**ARRAY, "data": b"\x00" * 8}), ["bytes"]),
    (
        "nan in array",
        _mutate(GOOD, position={**ARRAY, "data": np.full(18, np.nan).tobytes()}),
        ["NaN"],
    ),
    ("list of floats", _mutate(GOOD, position=[0.0] * 18), ["array record"]),
]


@pytest.mark.parametrize(("what", "payload", "words"), MALFORMED, ids=[c[0] for c in MALFORMED])
def test_malformed_payloads_raise_decode_error(what: str, payload: bytes, words: list[str]) -> None:
    with pytest.raises(m.DecodeError) as err:
        m.decode(m.JointCommand, payload)
    for w in words:
        assert w in str(err.value), what


@given(st.binary(max_size=200))
def test_random_bytes_never_crash_decode(data: bytes) -> None:
    with contextlib.suppress(m.DecodeError):
        m.decode(m.FootTargets, data)


def test_key_table_is_documented_and_typed() -> None:
    assert (ROOT / "docs" / "keys.md").read_text() == keys.markdown_table()
    for spec in keys.KEYS.values():
        assert spec.message in m.ALL_MESSAGES
        assert spec.expr("r1").startswith("hexapod/r1/")
    assert keys.spec_for("hexapod/r1/status/legs", "r1").message is m.ServiceStatus
    truth_readers = {
        s for k, spec in keys.KEYS.items() if k.startswith("truth/") for s in spec.subscribers
    }
    assert truth_readers.isdisjoint({"guidance", "tilt", "planner", "height", "legs"})
