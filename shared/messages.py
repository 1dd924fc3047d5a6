"""Typed bus messages, msgpack on the wire, checked at decode (design point 3).

A message is a frozen dataclass whose fields are `float`, `int`, `bool`, `str`, `dict`
(plain data) or `numpy.ndarray`. Arrays travel as `{"dtype": "<f8", "shape": [6, 3], "data":
<raw bytes>}`. Every message carries `stamp`: bus time in seconds (the clock's time in the sim,
wall time on hardware).

Each field declares its range once, with the type, through a field helper: `num(lo, hi, unit)`
for floats, `integer(lo, hi)`, `text(max_len)`, `arr(dtype, shape, doc, lo, hi)` (-1 in a shape
is any length, up to `max_len`), `stamps()` for a map of key suffixes to stamps, `counts()`
for a map of counter names to counts, `data()` for free plain data. `decode(cls, payload)`
raises `DecodeError` naming the message and field for anything outside the schema: unknown or
missing fields, wrong types, values out of range (NaN and infinity always are), array bytes
that do not match dtype and shape, per-item arrays of different lengths (`SAME_LENGTH`).
Constructing a message checks nothing: the publisher is trusted with its own output, the
receiver never with its input.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import msgpack
import numpy as np

from shared.lifecycle import OPERATOR_ACTIONS, ROBOT_STATES
from shared.safeyaml import short_repr


class DecodeError(ValueError):
    """A payload that does not match its message schema."""


# Stamps in s: bus time, or wall time on hardware (1.8e9 s in 2027). 4e9 s x 1e9 = 4e18 ns
# stays well inside int64 and uint64 nanoseconds (MCAP log times: 9.2e18) and inside the uint32
# seconds of a Foxglove timestamp (4.29e9), so no stamp that decodes overflows a reader.
MAX_STAMP_S = 4.0e9
MAX_TEXT = 64  # characters of a name or state string
MAX_INT = 2**53  # integers beyond this lose precision as floats in the readers
TURN = 2.0 * math.pi  # rad: attitude and joint angles stay within one turn either way
WORLD_M = 1.0e5  # m: world coordinates (100 km around the origin)
BODY_M = 10.0  # m: body-frame coordinates (the legs reach a fraction of this)
LEG_IDS = (1, 6)  # leg ids, legs 1..6
MAX_LEGS = 6  # entries of a per-leg list
MAX_PATH_POINTS = 200  # terrain points of one request (planner: 3 legs x 15 along the swing
#                        paths, 6 x 25 probes around the next two steps' footholds)
MAX_WAYPOINTS = 10_000  # points of a mission
MAX_DEPTH_PX = 4096  # rows or columns of a depth frame
MIN_DEPTH_PX = 16  # rows or columns of a depth frame (camera.width_px, height_px: >= 16)

SMALL_ARRAY = 64  # elements: range-checked in Python below this, by numpy above

Check = Callable[[str, Any], Any]  # (field label, raw value) -> decoded value, or DecodeError


def num(lo: float, hi: float, unit: str, doc: str = "") -> Any:
    """A finite float field within [lo, hi] (in `unit`)."""
    return field(metadata={"range": (lo, hi), "unit": unit, "doc": doc})


def integer(lo: int, hi: int = MAX_INT, doc: str = "") -> Any:
    """An integer field within [lo, hi]."""
    return field(metadata={"range": (lo, hi), "doc": doc})


def text(max_len: int = MAX_TEXT, doc: str = "") -> Any:
    """A string field of at most `max_len` characters."""
    return field(metadata={"max_len": max_len, "doc": doc})


def choice(values: tuple[str, ...], doc: str = "") -> Any:
    """A string field that is one of `values`."""
    return field(metadata={"choices": values, "doc": doc})


def stamps(doc: str = "") -> Any:
    """A map of key suffixes (strings) to stamps (s, within [0, MAX_STAMP_S])."""
    return field(metadata={"values": (0.0, MAX_STAMP_S), "doc": doc})


def counts(doc: str = "") -> Any:
    """A map of counter names (strings) to counts (integers >= 0)."""
    return field(metadata={"values": (0, 2**63 - 1), "doc": doc})


def flag(doc: str = "") -> Any:
    """A bool field added later: false where an older publisher or recording lacks it."""
    return field(default_factory=bool, metadata={"doc": doc})


def data(doc: str = "") -> Any:
    """A map of names (strings) to any plain data (strings, numbers, lists, maps)."""
    return field(metadata={"doc": doc})


def arr(
    dtype: str,
    shape: tuple[int, ...],
    doc: str = "",
    lo: float | None = None,
    hi: float | None = None,
    max_len: int = MAX_WAYPOINTS,
    min_len: int = 0,
    empty: bool = False,
) -> Any:
    """An ndarray field with a fixed dtype and shape (-1 = any length from `min_len` to
    `max_len` on that axis) and, for numbers, every element within [lo, hi] (floats are
    always finite). `empty`: the constructor's default is a zero-length array (a field added
    later; the wire format still carries it)."""
    rest = tuple(0 if n < 0 else n for n in shape[1:])
    default = (lambda: np.zeros((0, *rest), dtype)) if empty else dataclasses.MISSING
    return field(
        default_factory=default,
        metadata={
            "dtype": np.dtype(dtype).str,
            "shape": shape,
            "range": None if lo is None else (lo, hi),
            "max_len": max_len,
            "min_len": min_len,
            "doc": doc,
        },
    )


def stamp_field() -> Any:
    return num(0.0, MAX_STAMP_S, "s", "bus time (wall time on hardware)")


def _encode_array(a: np.ndarray) -> dict[str, Any]:
    # tobytes is C order for any layout; a 0-d array travels as one element of shape [1].
    return {"dtype": a.dtype.str, "shape": list(a.shape) or [1], "data": a.tobytes()}


def _wire(v: Any) -> Any:
    """A field's value as msgpack carries it."""
    return _encode_array(v) if isinstance(v, np.ndarray) else v


ARRAY_RECORD = frozenset(("dtype", "shape", "data"))


def _array_check(meta: typing.Mapping[str, Any]) -> Check:
    want_dtype, want_shape, limits = meta["dtype"], meta["shape"], meta["range"]
    min_len, max_len = meta["min_len"], meta["max_len"]
    dtype = np.dtype(want_dtype)
    floats = dtype.kind == "f"
    # A fixed shape (every message's but a few) is checked by one list comparison and fills a
    # byte count known here; a 1-D array needs no reshape.
    fixed = list(want_shape) if -1 not in want_shape else None
    fixed_bytes = None if fixed is None else dtype.itemsize * math.prod(fixed)
    flat = len(want_shape) == 1
    ints = [int] * len(want_shape)

    def shape_ok(shape: Any) -> bool:
        if fixed is not None:  # [18.0] and [True] equal lists of ints: the types decide
            return shape == fixed and list(map(type, shape)) == ints
        if not isinstance(shape, list) or list(map(type, shape)) != ints:
            return False
        return all(
            w == s or (w == -1 and min_len <= s <= max_len)
            for w, s in zip(want_shape, shape, strict=True)
        )

    def check(name: str, raw: Any) -> np.ndarray:
        if not isinstance(raw, dict) or raw.keys() != ARRAY_RECORD:
            raise DecodeError(f"{name}: expected an array record {{dtype, shape, data}}")
        if raw["dtype"] != want_dtype:  # the encoder writes numpy's `dtype.str`
            got = short_repr(raw["dtype"], 40)
            raise DecodeError(f"{name}: dtype {got}, expected {want_dtype}")
        shape = raw["shape"]
        if not shape_ok(shape):
            raise DecodeError(f"{name}: shape {short_repr(shape, 40)}, expected {list(want_shape)}")
        payload = raw["data"]
        size = dtype.itemsize * math.prod(shape) if fixed_bytes is None else fixed_bytes
        if not isinstance(payload, bytes) or len(payload) != size:
            raise DecodeError(
                f"{name}: {len(payload) if isinstance(payload, bytes) else 'no'} bytes do "
                f"not fill dtype {dtype.str} shape {shape}"
            )
        out = np.frombuffer(payload, dtype)  # dtype positional: numpy parses a keyword slowly
        if limits is not None and not _within(out, *limits):
            what = "NaN or infinity" if floats and not np.all(np.isfinite(out)) else "values"
            raise DecodeError(f"{name}: array holds {what} outside [{limits[0]:g}, {limits[1]:g}]")
        if limits is None and floats and not np.all(np.isfinite(out)):
            raise DecodeError(f"{name}: array holds NaN or infinity")
        return out if flat else out.reshape(shape)

    return check


def _within(a: np.ndarray, lo: float, hi: float) -> bool:
    """Every element of the 1-D `a` in [lo, hi]; false for NaN. Up to a few dozen elements
    (every message's arrays) Python's min, max and sum of a list beat two numpy reductions: a
    NaN may slip past min and max, never past the sum (NaN plus anything is NaN; an infinity,
    which could make one from a sum, fails min or max first)."""
    if a.size <= SMALL_ARRAY:
        values = a.tolist()
        if not values:
            return True
        total = sum(values)
        return lo <= min(values) and max(values) <= hi and total == total
    return bool(lo <= a.min() and a.max() <= hi)  # numpy's min and max propagate NaN


def _float_check(lo: float, hi: float, unit: str) -> Check:
    def check(name: str, value: Any) -> float:
        if type(value) is not float and (type(value) is not int):
            raise DecodeError(f"{name}: expected a number, got {type(value).__name__}")
        if not lo <= value <= hi:  # false for NaN
            raise DecodeError(f"{name}: {short_repr(value, 40)} {unit} outside [{lo:g}, {hi:g}]")
        return float(value)

    return check


def _int_check(lo: int, hi: int) -> Check:
    def check(name: str, value: Any) -> int:
        if type(value) is not int:
            raise DecodeError(f"{name}: expected an integer, got {type(value).__name__}")
        if not lo <= value <= hi:
            raise DecodeError(f"{name}: {short_repr(value, 40)} outside [{lo}, {hi}]")
        return value

    return check


def _bool_check(name: str, value: Any) -> bool:
    if type(value) is not bool:
        raise DecodeError(f"{name}: expected true or false, got {type(value).__name__}")
    return value


def _str_check(max_len: int, choices: tuple[str, ...] | None = None) -> Check:
    def check(name: str, value: Any) -> str:
        if type(value) is not str:
            raise DecodeError(f"{name}: expected a string, got {type(value).__name__}")
        if len(value) > max_len:
            raise DecodeError(f"{name}: {len(value)} characters, at most {max_len}")
        if choices is not None and value not in choices:
            raise DecodeError(f"{name}: {short_repr(value, 40)}, expected one of {choices}")
        return value

    return check


def _map_check(value_check: Check | None) -> Check:
    def check(name: str, value: Any) -> dict[str, Any]:
        if type(value) is not dict:
            raise DecodeError(f"{name}: expected a mapping, got {type(value).__name__}")
        for k, v in value.items():
            if type(k) is not str or len(k) > MAX_TEXT:
                raise DecodeError(f"{name}: key {short_repr(k, 40)} is not a name")
            if value_check is not None:
                try:
                    value_check(name, v)
                except DecodeError:  # checked again to name the entry: no label per valid one
                    value_check(f"{name}[{k}]", v)
        return value

    return check


def _field_check(label: str, tp: Any, meta: typing.Mapping[str, Any]) -> Check:
    """The check of one field, from its type and the metadata of its field helper."""
    if tp is np.ndarray:
        return _array_check(meta)
    if tp is bool:
        return _bool_check
    if tp is str:
        return _str_check(meta.get("max_len", MAX_TEXT), meta.get("choices"))
    if tp is float or tp is int:
        if "range" not in meta:
            raise TypeError(f"{label}: a number field needs its range (num or integer)")
        lo, hi = meta["range"]
        return _float_check(lo, hi, meta.get("unit", "")) if tp is float else _int_check(lo, hi)
    if typing.get_origin(tp) is dict:
        values = meta.get("values")
        value_tp = typing.get_args(tp)[1]
        if values is None:
            return _map_check(None)
        lo, hi = values
        return _map_check(_float_check(lo, hi, "s") if value_tp is float else _int_check(lo, hi))
    raise TypeError(f"{label}: unsupported field type {tp}")


@dataclass(frozen=True)
class Message:
    """Base of every bus message; `stamp` is bus time in seconds."""

    NAME: ClassVar[str] = "Message"
    # Groups of array fields that hold one entry per item: their first axes must agree.
    SAME_LENGTH: ClassVar[tuple[tuple[str, ...], ...]] = ()
    stamp: float = stamp_field()

    def encode(self) -> bytes:
        return encode(self)


_SCHEMAS: dict[type, tuple[frozenset[str], tuple[tuple[str, str, Check], ...]]] = {}
_LATER: dict[type, dict[str, Callable[[], Any]]] = {}  # fields added later: their defaults


def _later_fields(cls: type) -> dict[str, Callable[[], Any]]:
    """Name -> default factory of the fields of `cls` added later (`arr(..., empty=True)`,
    `flag`): a payload of an older publisher or recording without them decodes with their
    defaults."""
    later = _LATER.get(cls)
    if later is None:
        later = _LATER[cls] = {
            f.name: f.default_factory
            for f in dataclasses.fields(cls)
            if f.default_factory is not dataclasses.MISSING
        }
    return later


def _schema(cls: type) -> tuple[frozenset[str], tuple[tuple[str, str, Check], ...]]:
    """Field names and (name, label, check) per field of a message type, built at its first
    decode (a process decodes a few of the types; a field without its range fails there and
    in the round-trip test of every type) and kept: decoding runs for every sample."""
    cached = _SCHEMAS.get(cls)
    if cached is None:
        hints = typing.get_type_hints(cls)
        fields = dataclasses.fields(cls)
        checks = []
        for f in fields:
            label = f"{cls.NAME}.{f.name}"
            checks.append((f.name, label, _field_check(label, hints[f.name], f.metadata)))
        cached = (frozenset(f.name for f in fields), tuple(checks))
        _SCHEMAS[cls] = cached
    return cached


def field_range(cls: type[Message], name: str) -> tuple[float, float] | None:
    """The declared [lo, hi] of a number or array field (None if it has none)."""
    meta = next(f.metadata for f in dataclasses.fields(cls) if f.name == name)
    return meta.get("range") or meta.get("values")


_NAMES: dict[type, tuple[str, ...]] = {}


def encode(msg: Message) -> bytes:
    """msgpack bytes of a message; arrays as raw bytes with dtype and shape."""
    cls = type(msg)
    names = _NAMES.get(cls)
    if names is None:
        names = _NAMES[cls] = tuple(f.name for f in dataclasses.fields(cls))
    out: dict[str, Any] = {}
    for name in names:
        v = getattr(msg, name)
        out[name] = _wire(v)
    return msgpack.packb(out, use_bin_type=True)


M = typing.TypeVar("M", bound=Message)


def decode(cls: type[M], payload: bytes | bytearray | memoryview) -> M:
    """Decode and check a payload against `cls`; raises `DecodeError` on any mismatch."""
    try:
        raw = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise DecodeError(f"{cls.NAME}: not msgpack ({type(exc).__name__})") from None
    if not isinstance(raw, dict):
        raise DecodeError(f"{cls.NAME}: expected a map, got {type(raw).__name__}")
    names, schema = _schema(cls)
    if raw.keys() != names:
        extra, missing = set(raw) - names, names - set(raw)
        if extra:
            raise DecodeError(f"{cls.NAME}: unknown field {sorted(map(str, extra))[0][:MAX_TEXT]}")
        later = _later_fields(cls)
        if not missing <= later.keys():
            raise DecodeError(f"{cls.NAME}: missing field {sorted(missing - later.keys())[0]}")
        raw.update((name, _wire(later[name]())) for name in missing)
    values = {name: check(where, raw[name]) for name, where, check in schema}
    for group in cls.SAME_LENGTH:
        if len({len(values[name]) for name in group}) > 1:
            lengths = ", ".join(f"{name} {len(values[name])}" for name in group)
            raise DecodeError(f"{cls.NAME}: one entry per item expected, got {lengths}")
    # What the frozen dataclass's __init__ does, field by field, at a fraction of the cost:
    # every field is there (checked above) and messages have no __post_init__.
    msg = object.__new__(cls)
    msg.__dict__.update(values)
    return msg


# --- Clock and sensors (published by services/sim and services/hw_gateway alike) -----------


@dataclass(frozen=True)
class Clock(Message):
    """One control tick. In lockstep the sim publishes tick k+1 only after tick k's joint
    command arrived; `lockstep` tells controllers to wait for their synced inputs, and
    `sources` which sample of each sensor key belongs to this tick (Zenoh delivers each key on
    its own thread, so the clock may overtake the sensors published before it)."""

    NAME: ClassVar[str] = "Clock"
    tick: int = integer(0)
    # 0.1 ms to 1 s: a control period outside this is no control rate (config: 10-1000 Hz).
    period_s: float = num(1e-4, 1.0, "s", "control period")
    lockstep: bool
    sources: dict[str, float] = stamps("sensor key suffix -> stamp of its latest sample so far")


@dataclass(frozen=True)
class Imu(Message):
    """Body attitude (rad), angular rate (rad/s, body frame) and specific force (m/s^2)."""

    NAME: ClassVar[str] = "Imu"
    roll: float = num(-TURN, TURN, "rad")
    pitch: float = num(-TURN, TURN, "rad")
    yaw: float = num(-TURN, TURN, "rad")
    gyro: np.ndarray = arr("<f8", (3,), "rad/s, body x y z", -1e3, 1e3)
    accel: np.ndarray = arr("<f8", (3,), "m/s^2, body x y z", -1e4, 1e4)


@dataclass(frozen=True)
class LpsFix(Message):
    """Local positioning fix of the body origin in the world (m, ENU)."""

    NAME: ClassVar[str] = "LpsFix"
    position: np.ndarray = arr("<f8", (3,), "m, world x y z", -WORLD_M, WORLD_M)
    valid: bool


@dataclass(frozen=True)
class JointState(Message):
    """Measured joint angles (rad), rates (rad/s), efforts (N m); legs 1..6 x (coxa, femur,
    tibia), flattened to 18."""

    NAME: ClassVar[str] = "JointState"
    position: np.ndarray = arr("<f8", (18,), "rad", -TURN, TURN)
    velocity: np.ndarray = arr("<f8", (18,), "rad/s", -1e4, 1e4)
    effort: np.ndarray = arr("<f8", (18,), "N m", -1e4, 1e4)


@dataclass(frozen=True)
class DepthImage(Message):
    """A Z16 depth frame: uint16 millimetres of perpendicular depth, 0 = no return."""

    NAME: ClassVar[str] = "DepthImage"
    depth: np.ndarray = arr(
        "<u2", (-1, -1), "mm, rows x columns", max_len=MAX_DEPTH_PX, min_len=MIN_DEPTH_PX
    )
    fx: float = num(1.0, 1e5, "px")
    fy: float = num(1.0, 1e5, "px")
    cx: float = num(-1e5, 1e5, "px")
    cy: float = num(-1e5, 1e5, "px")
    depth_scale_m: float = num(1e-6, 1.0, "m", "metres per depth unit")


# --- Commands ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointCommand(Message):
    """18 joint angle targets (rad) for tick `tick`; never NaN, always within the limits (the
    decoder holds them to (-pi, pi], the receiver clips to the joint limits)."""

    NAME: ClassVar[str] = "JointCommand"
    tick: int = integer(0)
    position: np.ndarray = arr("<f8", (18,), "rad", -math.pi, math.pi)


@dataclass(frozen=True)
class MotionCommand(Message):
    """What the planner should walk: speed (m/s) in direction `crab` (rad from body +x,
    counter-clockwise) while turning at `yaw_rate` (rad/s, counter-clockwise). `settle`: this
    zero command ends the mission, so the planner settles on six feet at once; any other zero
    command (a stale fix, a pause) halts with the swing feet up, ready to resume the step."""

    NAME: ClassVar[str] = "MotionCommand"
    speed: float = num(-10.0, 10.0, "m/s")
    crab: float = num(-TURN, TURN, "rad")
    yaw_rate: float = num(-10.0, 10.0, "rad/s")
    settle: bool = flag("the mission is done: settle on six feet now (no halt)")


@dataclass(frozen=True)
class OperatorCommand(Message):
    """What the operator asks (`hexapod arm|disarm|stop|estop|walk`): see
    `shared.lifecycle.OperatorAction`. `seq` grows with each command of one operator session,
    so a gateway can tell a new `arm` from one it acted on. `speed`, `crab` and `yaw_rate` are
    the jog of a `walk` (zero otherwise), as in MotionCommand."""

    NAME: ClassVar[str] = "OperatorCommand"
    action: str = choice(OPERATOR_ACTIONS)
    seq: int = integer(0)
    speed: float = num(-10.0, 10.0, "m/s")
    crab: float = num(-TURN, TURN, "rad")
    yaw_rate: float = num(-10.0, 10.0, "rad/s")


@dataclass(frozen=True)
class RobotMode(Message):
    """The robot's life-cycle state for tick `tick` (`shared.lifecycle.RobotState`), published
    by legs with each joint command: `torque` false means the servos must be released (the sim
    lets the joints go limp, the gateway sends DISARM), `estop` that an e-stop is latched."""

    NAME: ClassVar[str] = "RobotMode"
    tick: int = integer(0)
    state: str = choice(ROBOT_STATES)
    torque: bool
    estop: bool


@dataclass(frozen=True)
class TiltCommand(Message):
    """Body roll and pitch commands (rad) that legs turn into per-foot height offsets."""

    NAME: ClassVar[str] = "TiltCommand"
    roll: float = num(-math.pi / 2, math.pi / 2, "rad")
    pitch: float = num(-math.pi / 2, math.pi / 2, "rad")
    state: str = text()


@dataclass(frozen=True)
class FootTargets(Message):
    """Planner output per tick: body-frame foot positions (m) for legs 1..6, before tilt."""

    NAME: ClassVar[str] = "FootTargets"
    tick: int = integer(0)
    feet: np.ndarray = arr("<f8", (6, 3), "m, body frame", -BODY_M, BODY_M)
    swing: np.ndarray = arr("|b1", (6,), "true = leg in swing")
    body_pose: np.ndarray = arr(
        "<f8", (4,), "planner's world body pose estimate x y z (m), yaw", -WORLD_M, WORLD_M
    )
    phase: float = num(0.0, 1.0, "stride", "gait phase")
    step_frequency_hz: float = num(0.0, 100.0, "Hz")
    step_index: int = integer(0)
    state: str = text()
    footing: np.ndarray = arr(
        "|u1",
        (-1,),
        "per leg, FOOTINGS code of its landing (swing) or stance (support); empty: from a "
        "planner without the account (an older recording)",
        0,
        2,
        MAX_LEGS,
        empty=True,
    )


# FootTargets.footing codes: the terrain height a foot lands (or stands) on was measured (a
# depth snapshot's), declared flat (gait.flat_start_radius_m) or neither (blind).
FOOTINGS = ("measured", "flat", "blind")
MEASURED, FLAT, BLIND = range(len(FOOTINGS))


@dataclass(frozen=True)
class Footholds(Message):
    """Predicted world footholds of the next swing (eqs. 6-10); also the height request."""

    NAME: ClassVar[str] = "Footholds"
    SAME_LENGTH = (
        ("legs", "world_xy"),
        ("support_legs", "support_world", "support_body"),
        ("path_legs", "path_xy"),
    )
    step_index: int = integer(0)
    legs: np.ndarray = arr("<i8", (-1,), "leg ids 1..6 of the swing feet", *LEG_IDS, MAX_LEGS)
    world_xy: np.ndarray = arr(
        "<f8", (-1, 2), "m, world x y of each foothold", -WORLD_M, WORLD_M, MAX_LEGS
    )
    support_legs: np.ndarray = arr("<i8", (-1,), "leg ids of the support feet", *LEG_IDS, MAX_LEGS)
    support_world: np.ndarray = arr(
        "<f8", (-1, 3), "m, world x y z of the support feet", -WORLD_M, WORLD_M, MAX_LEGS
    )
    support_body: np.ndarray = arr(
        "<f8", (-1, 3), "m, body frame x y z of the support feet", -BODY_M, BODY_M, MAX_LEGS
    )
    body_pose: np.ndarray = arr(
        "<f8", (4,), "world body pose estimate x y z (m), yaw (rad)", -WORLD_M, WORLD_M
    )
    # Points along the swing paths whose terrain heights the planner checks its paths against
    # (paper sec. 3.1.1, "any number of intermediate points"), then probe points around the
    # next two steps' footholds (under those legs' ids) that it looks for edges in.
    path_legs: np.ndarray = arr(
        "<i8", (-1,), "leg id of each swing path point", *LEG_IDS, MAX_PATH_POINTS, empty=True
    )
    path_xy: np.ndarray = arr(
        "<f8",
        (-1, 2),
        "m, world x y of each swing path point",
        -WORLD_M,
        WORLD_M,
        MAX_PATH_POINTS,
        empty=True,
    )
    # How far each foothold was moved off an edge (planner `edges`): world_xy is eqs. 6-10 of
    # the moved touchdown point, world_xy - shift_xy that of the gait's own.
    shift_xy: np.ndarray = arr(
        "<f8", (-1, 2), "m, world x y shift of each foothold", -1.0, 1.0, MAX_LEGS, empty=True
    )


@dataclass(frozen=True)
class HeightReply(Message):
    """Terrain heights at requested footholds (eqs. 11-14); `valid` false = unknown."""

    NAME: ClassVar[str] = "HeightReply"
    SAME_LENGTH = (
        ("legs", "height", "valid", "snapshot", "snapshot_age_s"),
        ("path_height", "path_valid"),
    )
    step_index: int = integer(0)
    legs: np.ndarray = arr("<i8", (-1,), "leg ids", *LEG_IDS, MAX_LEGS)
    height: np.ndarray = arr("<f8", (-1,), "m, world z (0 where unknown)", -1e3, 1e3, MAX_LEGS)
    valid: np.ndarray = arr("|b1", (-1,), "false = unknown", max_len=MAX_LEGS)
    snapshot: np.ndarray = arr(
        "<i8", (-1,), "snapshot sequence number used, -1 = none", -1, MAX_INT, MAX_LEGS
    )
    snapshot_age_s: np.ndarray = arr(
        "<f8", (-1,), "s, age of that snapshot", -MAX_STAMP_S, MAX_STAMP_S, MAX_LEGS
    )
    # The terrain at the request's swing path points (Footholds.path_xy), in their order.
    path_height: np.ndarray = arr(
        "<f8",
        (-1,),
        "m, world z at each path point (0 where unknown)",
        -1e3,
        1e3,
        MAX_PATH_POINTS,
        empty=True,
    )
    path_valid: np.ndarray = arr(
        "|b1", (-1,), "false = unknown", max_len=MAX_PATH_POINTS, empty=True
    )


@dataclass(frozen=True)
class Mission(Message):
    """A list of world waypoints (m) and an optional final heading; a new mission replaces the
    old one."""

    NAME: ClassVar[str] = "Mission"
    waypoints: np.ndarray = arr("<f8", (-1, 2), "m, world x y", -WORLD_M, WORLD_M)
    final_heading: np.ndarray = arr(
        "<f8",
        (-1,),
        "rad, world yaw at the last waypoint: none or one",
        -TURN,
        TURN,
        max_len=1,
        empty=True,
    )


@dataclass(frozen=True)
class GuidanceProgress(Message):
    """Where guidance is on its mission."""

    NAME: ClassVar[str] = "GuidanceProgress"
    leg_index: int = integer(0, MAX_WAYPOINTS)
    waypoints_total: int = integer(0, MAX_WAYPOINTS)
    waypoints_reached: int = integer(0, MAX_WAYPOINTS)
    cross_track_m: float = num(-2 * WORLD_M, 2 * WORLD_M, "m")
    in_track_m: float = num(-2 * WORLD_M, 2 * WORLD_M, "m")
    done: bool
    state: str = text()


@dataclass(frozen=True)
class ServiceStatus(Message):
    """About once a second per service: state and counters (messages in and out, decode
    errors, stale inputs, ...). `stamp` is wall time here, `bus_time` the last bus time seen."""

    NAME: ClassVar[str] = "ServiceStatus"
    service: str = text()
    pid: int = integer(0, 2**31 - 1)
    state: str = text()
    bus_time: float = stamp_field()
    counters: dict[str, int] = counts()
    details: dict[str, Any] = data()


# --- Ground truth (hexapod/<robot>/truth/...): written by the sim, read by no controller -----


@dataclass(frozen=True)
class TruthState(Message):
    """True body pose and feet, every tick."""

    NAME: ClassVar[str] = "TruthState"
    tick: int = integer(0)
    position: np.ndarray = arr("<f8", (3,), "m, world body origin", -WORLD_M, WORLD_M)
    rpy: np.ndarray = arr("<f8", (3,), "rad, roll pitch yaw", -TURN, TURN)
    feet: np.ndarray = arr("<f8", (6, 3), "m, world foot tip centres", -WORLD_M, WORLD_M)
    contact: np.ndarray = arr("|b1", (6,), "foot touches the terrain")
    force: np.ndarray = arr("<f8", (6,), "N, summed normal force per foot", -1e6, 1e6)
    body_ground_contact: bool


@dataclass(frozen=True)
class TruthTouchdown(Message):
    """A foot touched down: where, and the true terrain height there."""

    NAME: ClassVar[str] = "TruthTouchdown"
    leg: int = integer(*LEG_IDS)
    position: np.ndarray = arr("<f8", (3,), "m, world foot tip centre", -WORLD_M, WORLD_M)
    terrain_height: float = num(-WORLD_M, WORLD_M, "m")


@dataclass(frozen=True)
class TruthCollision(Message):
    """A swinging leg touched the terrain before touchdown."""

    NAME: ClassVar[str] = "TruthCollision"
    leg: int = integer(*LEG_IDS)
    link: str = text()
    position: np.ndarray = arr("<f8", (3,), "m, world contact point", -WORLD_M, WORLD_M)


@dataclass(frozen=True)
class RunInfo(Message):
    """Published once by the sim when a run starts and again when it ends."""

    NAME: ClassVar[str] = "RunInfo"
    scenario: str = text(256)
    event: str = text()
    ticks: int = integer(0)
    missed_ticks: int = integer(0)
    details: dict[str, Any] = data()


ALL_MESSAGES: tuple[type[Message], ...] = tuple(
    c
    for c in list(globals().values())
    if isinstance(c, type) and issubclass(c, Message) and c is not Message
)
BY_NAME: dict[str, type[Message]] = {c.NAME: c for c in ALL_MESSAGES}
