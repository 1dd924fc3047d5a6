"""Typed bus messages, msgpack on the wire, checked at decode (design point 3).

A message is a frozen dataclass whose fields are `float`, `int`, `bool`, `str`, `dict`
(plain data) or `numpy.ndarray`. Arrays travel as `{"dtype": "<f8", "shape": [6, 3], "data":
<raw bytes>}`; a field may fix its dtype and shape with `arr(dtype, shape)`, where -1 in a shape
is any length. Every message carries `stamp`: bus time in seconds (the clock's time in the sim,
wall time on hardware).

`decode(cls, payload)` raises `DecodeError` naming the message and field for anything that is
not exactly the schema: unknown or missing fields, wrong types, non-finite floats, array bytes
that do not match dtype and shape.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from dataclasses import dataclass, field
from typing import Any, ClassVar

import msgpack
import numpy as np


class DecodeError(ValueError):
    """A payload that does not match its message schema."""


def arr(dtype: str, shape: tuple[int, ...], doc: str = "") -> Any:
    """An ndarray field with a fixed dtype and shape (-1 = any length on that axis)."""
    return field(metadata={"dtype": np.dtype(dtype).str, "shape": shape, "doc": doc})


@functools.lru_cache(maxsize=64)
def _dtype(text: str) -> np.dtype | None:
    """numpy dtype of a dtype string, cached (a dtype is parsed for every array received)."""
    try:
        return np.dtype(text)
    except TypeError:
        return None


def _encode_array(a: np.ndarray) -> dict[str, Any]:
    a = np.ascontiguousarray(a)
    return {"dtype": a.dtype.str, "shape": list(a.shape), "data": a.tobytes()}


def _decode_array(name: str, raw: Any, meta: typing.Mapping[str, Any]) -> np.ndarray:
    if not isinstance(raw, dict) or set(raw) != {"dtype", "shape", "data"}:
        raise DecodeError(f"{name}: expected an array record {{dtype, shape, data}}")
    dtype = _dtype(raw["dtype"]) if isinstance(raw["dtype"], str) else None
    if dtype is None:
        raise DecodeError(f"{name}: unknown dtype {raw['dtype']!r}")
    shape = raw["shape"]
    if not isinstance(shape, list) or not all(isinstance(n, int) and n >= 0 for n in shape):
        raise DecodeError(f"{name}: bad shape {shape!r}")
    want_dtype, want_shape = meta.get("dtype"), meta.get("shape")
    if want_dtype is not None and dtype.str != want_dtype:
        raise DecodeError(f"{name}: dtype {dtype.str}, expected {want_dtype}")
    if want_shape is not None and (
        len(shape) != len(want_shape)
        or any(w not in (-1, s) for w, s in zip(want_shape, shape, strict=True))
    ):
        raise DecodeError(f"{name}: shape {shape}, expected {list(want_shape)}")
    data = raw["data"]
    if not isinstance(data, bytes) or len(data) != dtype.itemsize * math.prod(shape):
        raise DecodeError(
            f"{name}: {len(data) if isinstance(data, bytes) else 'no'} bytes do "
            f"not fill dtype {dtype.str} shape {shape}"
        )
    out = np.frombuffer(data, dtype=dtype).reshape(shape)
    if dtype.kind == "f" and not np.all(np.isfinite(out)):
        raise DecodeError(f"{name}: array holds NaN or infinity")
    return out


def _check_scalar(name: str, value: Any, tp: Any) -> Any:
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DecodeError(f"{name}: expected a number, got {type(value).__name__}")
        if not math.isfinite(value):
            raise DecodeError(f"{name}: {value} is not finite")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise DecodeError(f"{name}: expected an integer, got {type(value).__name__}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise DecodeError(f"{name}: expected true or false, got {type(value).__name__}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise DecodeError(f"{name}: expected a string, got {type(value).__name__}")
        return value
    if tp is dict or typing.get_origin(tp) is dict:
        if not isinstance(value, dict):
            raise DecodeError(f"{name}: expected a mapping, got {type(value).__name__}")
        return value
    raise TypeError(f"{name}: unsupported field type {tp}")


@dataclass(frozen=True)
class Message:
    """Base of every bus message; `stamp` is bus time in seconds."""

    NAME: ClassVar[str] = "Message"
    stamp: float

    def encode(self) -> bytes:
        return encode(self)


def _hints(cls: type) -> dict[str, Any]:
    cached = cls.__dict__.get("_hints_cache")
    if cached is None:
        cached = typing.get_type_hints(cls)
        cls._hints_cache = cached  # type: ignore[attr-defined]
    return cached


_SCHEMAS: dict[type, tuple[frozenset[str], tuple[tuple[str, str, Any, Any], ...]]] = {}


def _schema(cls: type) -> tuple[frozenset[str], tuple[tuple[str, str, Any, Any], ...]]:
    """Field names and (name, label, type, metadata) per field of a message type, built once:
    decoding runs for every sample every service receives."""
    cached = _SCHEMAS.get(cls)
    if cached is None:
        hints = _hints(cls)
        fields = dataclasses.fields(cls)
        cached = (
            frozenset(f.name for f in fields),
            tuple((f.name, f"{cls.NAME}.{f.name}", hints[f.name], f.metadata) for f in fields),
        )
        _SCHEMAS[cls] = cached
    return cached


def encode(msg: Message) -> bytes:
    """msgpack bytes of a message; arrays as raw bytes with dtype and shape."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(msg):
        v = getattr(msg, f.name)
        out[f.name] = _encode_array(np.asarray(v)) if isinstance(v, np.ndarray) else v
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
            raise DecodeError(f"{cls.NAME}: unknown field {sorted(map(str, extra))[0]}")
        raise DecodeError(f"{cls.NAME}: missing field {sorted(missing)[0]}")
    values = {}
    for name, where, tp, meta in schema:
        if tp is np.ndarray:
            values[name] = _decode_array(where, raw[name], meta)
        else:
            values[name] = _check_scalar(where, raw[name], tp)
    return cls(**values)


# --- Clock and sensors (published by services/sim and services/hw_gateway alike) -----------


@dataclass(frozen=True)
class Clock(Message):
    """One control tick. In lockstep the sim publishes tick k+1 only after tick k's joint
    command arrived; `lockstep` tells controllers to wait for their synced inputs, and
    `sources` which sample of each sensor key belongs to this tick (Zenoh delivers each key on
    its own thread, so the clock may overtake the sensors published before it)."""

    NAME: ClassVar[str] = "Clock"
    tick: int
    period_s: float
    lockstep: bool
    sources: dict[str, float]  # sensor key suffix -> stamp of its latest sample published so far


@dataclass(frozen=True)
class Imu(Message):
    """Body attitude (rad), angular rate (rad/s, body frame) and specific force (m/s^2)."""

    NAME: ClassVar[str] = "Imu"
    roll: float
    pitch: float
    yaw: float
    gyro: np.ndarray = arr("<f8", (3,), "rad/s, body x y z")
    accel: np.ndarray = arr("<f8", (3,), "m/s^2, body x y z")


@dataclass(frozen=True)
class LpsFix(Message):
    """Local positioning fix of the body origin in the world (m, ENU)."""

    NAME: ClassVar[str] = "LpsFix"
    position: np.ndarray = arr("<f8", (3,), "m, world x y z")
    valid: bool


@dataclass(frozen=True)
class JointState(Message):
    """Measured joint angles (rad), rates (rad/s), efforts (N m); legs 1..6 x (coxa, femur,
    tibia), flattened to 18."""

    NAME: ClassVar[str] = "JointState"
    position: np.ndarray = arr("<f8", (18,), "rad")
    velocity: np.ndarray = arr("<f8", (18,), "rad/s")
    effort: np.ndarray = arr("<f8", (18,), "N m")


@dataclass(frozen=True)
class DepthImage(Message):
    """A Z16 depth frame: uint16 millimetres of perpendicular depth, 0 = no return."""

    NAME: ClassVar[str] = "DepthImage"
    depth: np.ndarray = arr("<u2", (-1, -1), "mm, rows x columns")
    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale_m: float


# --- Commands ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointCommand(Message):
    """18 joint angle targets (rad) for tick `tick`; never NaN, always within the limits."""

    NAME: ClassVar[str] = "JointCommand"
    tick: int
    position: np.ndarray = arr("<f8", (18,), "rad")


@dataclass(frozen=True)
class MotionCommand(Message):
    """What the planner should walk: speed (m/s) in direction `crab` (rad from body +x,
    counter-clockwise) while turning at `yaw_rate` (rad/s, counter-clockwise)."""

    NAME: ClassVar[str] = "MotionCommand"
    speed: float
    crab: float
    yaw_rate: float


@dataclass(frozen=True)
class TiltCommand(Message):
    """Body roll and pitch commands (rad) that legs turn into per-foot height offsets."""

    NAME: ClassVar[str] = "TiltCommand"
    roll: float
    pitch: float
    state: str


@dataclass(frozen=True)
class FootTargets(Message):
    """Planner output per tick: body-frame foot positions (m) for legs 1..6, before tilt."""

    NAME: ClassVar[str] = "FootTargets"
    tick: int
    feet: np.ndarray = arr("<f8", (6, 3), "m, body frame")
    swing: np.ndarray = arr("|b1", (6,), "true = leg in swing")
    body_pose: np.ndarray = arr("<f8", (4,), "planner's world body pose estimate x y z (m), yaw")
    phase: float
    step_frequency_hz: float
    step_index: int
    state: str


@dataclass(frozen=True)
class Footholds(Message):
    """Predicted world footholds of the next swing (eqs. 6-10); also the height request."""

    NAME: ClassVar[str] = "Footholds"
    step_index: int
    legs: np.ndarray = arr("<i8", (-1,), "leg ids 1..6 of the swing feet")
    world_xy: np.ndarray = arr("<f8", (-1, 2), "m, world x y of each foothold")
    support_legs: np.ndarray = arr("<i8", (-1,), "leg ids of the support feet")
    support_world: np.ndarray = arr("<f8", (-1, 3), "m, world x y z of the support feet")
    support_body: np.ndarray = arr("<f8", (-1, 3), "m, body frame x y z of the support feet")
    body_pose: np.ndarray = arr("<f8", (4,), "world body pose estimate x y z (m), yaw (rad)")


@dataclass(frozen=True)
class HeightReply(Message):
    """Terrain heights at requested footholds (eqs. 11-14); `valid` false = unknown."""

    NAME: ClassVar[str] = "HeightReply"
    step_index: int
    legs: np.ndarray = arr("<i8", (-1,), "leg ids")
    height: np.ndarray = arr("<f8", (-1,), "m, world z (0 where unknown)")
    valid: np.ndarray = arr("|b1", (-1,), "false = unknown")
    snapshot: np.ndarray = arr("<i8", (-1,), "snapshot sequence number used, -1 = none")
    snapshot_age_s: np.ndarray = arr("<f8", (-1,), "s, age of that snapshot")


@dataclass(frozen=True)
class Mission(Message):
    """A list of world waypoints (m); a new mission replaces the old one."""

    NAME: ClassVar[str] = "Mission"
    waypoints: np.ndarray = arr("<f8", (-1, 2), "m, world x y")


@dataclass(frozen=True)
class GuidanceProgress(Message):
    """Where guidance is on its mission."""

    NAME: ClassVar[str] = "GuidanceProgress"
    leg_index: int
    waypoints_total: int
    waypoints_reached: int
    cross_track_m: float
    in_track_m: float
    done: bool
    state: str


@dataclass(frozen=True)
class ServiceStatus(Message):
    """About once a second per service: state and counters (messages in and out, decode
    errors, stale inputs, ...). `stamp` is wall time here, `bus_time` the last bus time seen."""

    NAME: ClassVar[str] = "ServiceStatus"
    service: str
    pid: int
    state: str
    bus_time: float
    counters: dict[str, int]
    details: dict[str, Any]


# --- Ground truth (hexapod/<robot>/truth/...): written by the sim, read by no controller -----


@dataclass(frozen=True)
class TruthState(Message):
    """True body pose and feet, every tick."""

    NAME: ClassVar[str] = "TruthState"
    tick: int
    position: np.ndarray = arr("<f8", (3,), "m, world body origin")
    rpy: np.ndarray = arr("<f8", (3,), "rad, roll pitch yaw")
    feet: np.ndarray = arr("<f8", (6, 3), "m, world foot tip centres")
    contact: np.ndarray = arr("|b1", (6,), "foot touches the terrain")
    force: np.ndarray = arr("<f8", (6,), "N, summed normal force per foot")
    body_ground_contact: bool


@dataclass(frozen=True)
class TruthTouchdown(Message):
    """A foot touched down: where, and the true terrain height there."""

    NAME: ClassVar[str] = "TruthTouchdown"
    leg: int
    position: np.ndarray = arr("<f8", (3,), "m, world foot tip centre")
    terrain_height: float


@dataclass(frozen=True)
class TruthCollision(Message):
    """A swinging leg touched the terrain before touchdown."""

    NAME: ClassVar[str] = "TruthCollision"
    leg: int
    link: str
    position: np.ndarray = arr("<f8", (3,), "m, world contact point")


@dataclass(frozen=True)
class RunInfo(Message):
    """Published once by the sim when a run starts and again when it ends."""

    NAME: ClassVar[str] = "RunInfo"
    scenario: str
    event: str
    ticks: int
    missed_ticks: int
    details: dict[str, Any]


ALL_MESSAGES: tuple[type[Message], ...] = tuple(
    c
    for c in list(globals().values())
    if isinstance(c, type) and issubclass(c, Message) and c is not Message
)
BY_NAME: dict[str, type[Message]] = {c.NAME: c for c in ALL_MESSAGES}
