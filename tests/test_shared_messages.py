"""Message codec: round trips, arrays as raw bytes, and a clear error for every malformation."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import msgpack
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from message_gen import junk, mutated, random_message, within_declared_ranges

from shared import keys
from shared import messages as m

ROOT = Path(__file__).resolve().parent.parent


def sample(cls: type[m.Message], seed: int = 0) -> m.Message:
    """A valid instance of any message type, built from its schema."""
    return random_message(cls, np.random.default_rng(seed))


@pytest.mark.parametrize("cls", m.ALL_MESSAGES, ids=lambda c: c.NAME)
def test_every_message_round_trips(cls: type[m.Message]) -> None:
    for seed in range(20):  # values anywhere in the declared ranges, their edges included
        msg = sample(cls, seed)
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
    ("nan stamp", _mutate(GOOD, stamp=float("nan")), ["JointCommand.stamp", "nan s outside"]),
    ("negative stamp", _mutate(GOOD, stamp=-1.0), ["JointCommand.stamp", "outside"]),
    # Defect 3: 1e18 s is 1e27 ns, beyond MCAP's uint64 log time and Foxglove's uint32 s.
    ("stamp 1e18", _mutate(GOOD, stamp=1e18), ["JointCommand.stamp", "outside [0, 4e+09]"]),
    ("negative tick", _mutate(GOOD, tick=-1), ["JointCommand.tick", "outside"]),
    ("wrong shape", _mutate(GOOD, position={**ARRAY, "shape": [17]}), ["shape [17]"]),
    (
        "wrong dtype",
        _mutate(GOOD, position={**ARRAY, "dtype": "<f4"}),
        ["dtype '<f4', expected <f8"],
    ),
    ("unhashable dtype", _mutate(GOOD, position={**ARRAY, "dtype": [1]}), ["dtype [1]"]),
    ("nonsense dtype", _mutate(GOOD, position={**ARRAY, "dtype": "zz9"}), ["dtype 'zz9'"]),
    ("bool shape", _mutate(GOOD, position={**ARRAY, "shape": [True] * 18}), ["shape"]),
    ("short data", _mutate(GOOD, position={**ARRAY, "data": b"\x00" * 8}), ["bytes"]),
    (
        "nan in array",
        _mutate(GOOD, position={**ARRAY, "data": np.full(18, np.nan).tobytes()}),
        ["NaN"],
    ),
    (
        "joint angle beyond a half turn",
        _mutate(GOOD, position={**ARRAY, "data": np.full(18, 8.45).tobytes()}),
        ["JointCommand.position", "outside [-3.14159, 3.14159]"],
    ),
    ("list of floats", _mutate(GOOD, position=[0.0] * 18), ["array record"]),
]


@pytest.mark.parametrize(("what", "payload", "words"), MALFORMED, ids=[c[0] for c in MALFORMED])
def test_malformed_payloads_raise_decode_error(what: str, payload: bytes, words: list[str]) -> None:
    with pytest.raises(m.DecodeError) as err:
        m.decode(m.JointCommand, payload)
    for w in words:
        assert w in str(err.value), what


def _one_bad(position: int, value: float) -> bytes:
    data = np.linspace(-1.0, 1.0, 18)
    data[position] = value
    return _mutate(GOOD, position={**ARRAY, "data": data.tobytes()})


@pytest.mark.parametrize("position", [0, 9, 17])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_one_non_finite_element_among_valid_ones_is_refused(position: int, value: float) -> None:
    # A NaN between valid values slips past min and max: the range check must still see it.
    with pytest.raises(m.DecodeError, match="NaN or infinity"):
        m.decode(m.JointCommand, _one_bad(position, value))


def test_a_decoded_message_equals_the_constructed_one() -> None:
    msg = m.Clock(stamp=1.0, tick=50, period_s=0.02, lockstep=True, sources={"sensors/imu": 1.0})
    back = m.decode(m.Clock, msg.encode())
    assert back == msg
    with pytest.raises(dataclasses.FrozenInstanceError):
        back.tick = 3  # type: ignore[misc]


CLOCK = m.Clock(stamp=1.0, tick=50, period_s=0.02, lockstep=True, sources={"sensors/imu": 1.0})
# Defect 1: one such clock crashed planner, tilt and guidance, or drove joints past limits.
BAD_CLOCKS = [
    ("source stamp a string", {"sources": {"sensors/imu": "x"}}, "Clock.sources[sensors/imu]"),
    ("source stamp NaN", {"sources": {"sensors/imu": float("nan")}}, "Clock.sources"),
    ("source key not a name", {"sources": {"k" * 65: 1.0}}, "is not a name"),
    ("negative period", {"period_s": -1.0}, "Clock.period_s: -1.0 s outside"),
    ("zero period", {"period_s": 0.0}, "Clock.period_s"),
    ("period of an hour", {"period_s": 3600.0}, "Clock.period_s"),
    ("negative tick", {"tick": -5}, "Clock.tick"),
    ("tick beyond 2**53", {"tick": 2**60}, "Clock.tick"),
]


@pytest.mark.parametrize(("what", "changes", "words"), BAD_CLOCKS, ids=[c[0] for c in BAD_CLOCKS])
def test_bad_clocks_are_decode_errors(what: str, changes: dict, words: str) -> None:
    with pytest.raises(m.DecodeError, match=re.escape(words)):
        m.decode(m.Clock, _mutate(CLOCK.encode(), **changes))


RANGED = [
    (m.FootTargets, "phase", 1.5),
    (m.TruthTouchdown, "leg", 7),
    (m.TruthCollision, "leg", 0),
    (m.ServiceStatus, "counters", {"msgs_in": -3}),
    (m.ServiceStatus, "counters", {"msgs_in": 1.5}),
    (m.ServiceStatus, "state", "s" * 65),
    (m.DepthImage, "fx", 0.0),
    (m.TiltCommand, "roll", 2.0),
]


@pytest.mark.parametrize(("cls", "name", "value"), RANGED, ids=lambda v: str(v)[:20])
def test_out_of_range_fields_are_decode_errors(cls: type[m.Message], name: str, value: object):
    payload = _mutate(sample(cls).encode(), **{name: value})
    with pytest.raises(m.DecodeError, match=re.escape(f"{cls.NAME}.{name}")):
        m.decode(cls, payload)


def test_stamp_1e18_is_refused_by_every_decoder() -> None:
    for cls in m.ALL_MESSAGES:
        with pytest.raises(m.DecodeError, match="stamp"):
            m.decode(cls, _mutate(sample(cls).encode(), stamp=1e18))


@pytest.mark.parametrize("shape", [[0, 0], [1, 1], [15, 424], [240, 4097]])
def test_depth_frames_too_small_or_too_big_are_decode_errors(shape: list[int]) -> None:
    """A 1 x 1 depth frame (valid before) crashed the height node's terrain search (the
    bus fuzz found it)."""
    raw = {"dtype": "<u2", "shape": shape, "data": bytes(2 * shape[0] * shape[1])}
    with pytest.raises(m.DecodeError, match=r"DepthImage\.depth: shape"):
        m.decode(m.DepthImage, _mutate(sample(m.DepthImage).encode(), depth=raw))


def test_array_lengths_are_bounded() -> None:
    legs = np.arange(7, dtype="<i8") % 6 + 1
    raw = {"dtype": "<i8", "shape": [7], "data": legs.tobytes()}
    with pytest.raises(m.DecodeError, match=r"Footholds\.legs: shape"):
        m.decode(m.Footholds, _mutate(sample(m.Footholds).encode(), legs=raw))


def _decode_or_refuse(cls: type[m.Message], payload: bytes) -> None:
    """Only DecodeError may escape a decoder; what decodes holds its declared ranges."""
    try:
        msg = m.decode(cls, payload)
    except m.DecodeError:
        return
    assert within_declared_ranges(msg), msg


SEEDS = st.integers(0, 2**32 - 1)
CLASSES = st.sampled_from(m.ALL_MESSAGES)


@given(CLASSES, st.binary(max_size=200))
def test_random_bytes_never_crash_decode(cls: type[m.Message], data: bytes) -> None:
    _decode_or_refuse(cls, data)


@given(CLASSES, SEEDS)
def test_generated_junk_never_crashes_decode(cls: type[m.Message], seed: int) -> None:
    _decode_or_refuse(cls, junk(cls, np.random.default_rng(seed)))


@given(CLASSES, SEEDS)
def test_near_valid_payloads_never_crash_decode(cls: type[m.Message], seed: int) -> None:
    _decode_or_refuse(cls, mutated(cls, np.random.default_rng(seed)))


PLAIN = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**64 - 1)
    | st.floats()
    | st.text(max_size=8)
    | st.binary(),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=12,
)


@given(CLASSES, st.data())
def test_arbitrary_msgpack_never_crashes_decode(cls: type[m.Message], data: st.DataObject):
    names = [f.name for f in dataclasses.fields(cls)]
    raw = data.draw(PLAIN | st.fixed_dictionaries({n: PLAIN for n in names}))
    _decode_or_refuse(cls, msgpack.packb(raw, use_bin_type=True))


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


def test_a_payload_without_the_fields_added_later_decodes_with_their_defaults() -> None:
    """An older publisher or recording (before the swing path points) still decodes; a missing
    field that has no default is still an error."""
    full = m.HeightReply(
        stamp=1.0,
        step_index=2,
        legs=np.array([1], "<i8"),
        height=np.zeros(1),
        valid=np.ones(1, bool),
        snapshot=np.zeros(1, "<i8"),
        snapshot_age_s=np.zeros(1),
    )
    raw = msgpack.unpackb(full.encode())
    old = {k: v for k, v in raw.items() if not k.startswith("path_")}
    back = m.decode(m.HeightReply, msgpack.packb(old, use_bin_type=True))
    assert back.path_height.shape == (0,) and back.path_valid.dtype == bool
    del old["valid"]
    with pytest.raises(m.DecodeError, match="missing field valid"):
        m.decode(m.HeightReply, msgpack.packb(old, use_bin_type=True))


def test_a_motion_command_without_settle_decodes_as_a_halt() -> None:
    """A recording from before MotionCommand.settle: its zero commands are halts."""
    raw = msgpack.unpackb(m.MotionCommand(1.0, 0.0, 0.0, 0.0, settle=True).encode())
    assert raw.pop("settle") is True
    back = m.decode(m.MotionCommand, msgpack.packb(raw, use_bin_type=True))
    assert back == m.MotionCommand(1.0, 0.0, 0.0, 0.0) and back.settle is False
    with pytest.raises(m.DecodeError, match="settle: expected true or false"):
        m.decode(m.MotionCommand, msgpack.packb({**raw, "settle": 1}, use_bin_type=True))
