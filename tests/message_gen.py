"""Generated bus messages from the declared schemas (`shared.messages` field helpers): valid
ones with values anywhere in their ranges (the edges included), near-valid payloads with one
field broken, and random msgpack. Used by the decoder property tests and `tests/fuzz_bus.py`."""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any

import msgpack
import numpy as np

from shared import messages as m

# Values that break a field of any kind: wrong types, NaN, infinities, huge numbers.
WILD: tuple[Any, ...] = (
    None,
    True,
    "x",
    "",
    b"\x00",
    [],
    {},
    [1.0, 2.0],
    {"a": "b"},
    math.nan,
    math.inf,
    -math.inf,
    1e18,
    -1e18,
    2**63,
    -(2**63),
    -1,
    0,
    1.5,
    "y" * 300,
)


def _number(rng: np.random.Generator, lo: float, hi: float, integer: bool) -> Any:
    """A number in [lo, hi], an edge one time in three."""
    pick = rng.integers(6)
    if pick == 0:
        return lo
    if pick == 1:
        return hi
    if integer:
        span = min(hi, lo + 1000) if rng.integers(2) else hi
        return int(rng.integers(lo, span, endpoint=True))
    return float(rng.uniform(lo, hi))


def _array(rng: np.random.Generator, meta: typing.Mapping[str, Any]) -> np.ndarray:
    shape = tuple(
        int(
            rng.integers(
                meta["min_len"], max(meta["min_len"], min(7, meta["max_len"])), endpoint=True
            )
        )
        if n == -1
        else n
        for n in meta["shape"]
    )
    dtype = np.dtype(meta["dtype"])
    if dtype.kind == "b":
        return rng.integers(0, 2, size=shape).astype(dtype)
    if meta["range"] is None:  # uint16 depth: any value
        return rng.integers(0, 2**16, size=shape).astype(dtype)
    lo, hi = meta["range"]
    values = np.array(
        [_number(rng, lo, hi, dtype.kind == "i") for _ in range(math.prod(shape))], dtype=dtype
    )
    return values.reshape(shape)


def _value(rng: np.random.Generator, tp: Any, meta: typing.Mapping[str, Any]) -> Any:
    if tp is np.ndarray:
        return _array(rng, meta)
    if tp is bool:
        return bool(rng.integers(2))
    if tp is str and "choices" in meta:
        return meta["choices"][rng.integers(len(meta["choices"]))]
    if tp is str:
        return "".join(chr(int(c)) for c in rng.integers(32, 0x2FF, rng.integers(0, 9)))
    if tp is float or tp is int:
        return _number(rng, *meta["range"], tp is int)
    values = meta.get("values")
    if values is None:  # free plain data
        return {"n": int(rng.integers(-5, 5)), "s": "v", "l": [1.5, "w"], "m": {"k": None}}
    integer = typing.get_args(tp)[1] is int
    return {f"sensors/k{i}": _number(rng, *values, integer) for i in range(rng.integers(0, 4))}


def random_message(cls: type[m.Message], rng: np.random.Generator) -> m.Message:
    """A valid message of `cls`: every field within its declared range, often at an edge;
    the arrays of a `SAME_LENGTH` group cut to one length."""
    hints = typing.get_type_hints(cls)
    values = {f.name: _value(rng, hints[f.name], f.metadata) for f in dataclasses.fields(cls)}
    for group in cls.SAME_LENGTH:
        n = min(len(values[name]) for name in group)
        values.update({name: values[name][:n] for name in group})
    return cls(**values)


def mutated(cls: type[m.Message], rng: np.random.Generator) -> bytes:
    """A valid message of `cls` with one field replaced by a wild value, removed, or joined by
    an unknown one, or an array record broken."""
    raw = msgpack.unpackb(random_message(cls, rng).encode())
    name = sorted(raw)[rng.integers(len(raw))]
    pick = rng.integers(5)
    if pick == 0:
        del raw[name]
    elif pick == 1:
        raw["unknown"] = 1
    elif pick == 2 and isinstance(raw[name], dict) and "data" in raw[name]:
        part = ("dtype", "shape", "data")[rng.integers(3)]
        raw[name] = {**raw[name], part: WILD[rng.integers(len(WILD))]}
    else:
        raw[name] = WILD[rng.integers(len(WILD))]
    return msgpack.packb(raw, use_bin_type=True)


def random_msgpack(rng: np.random.Generator, depth: int = 0) -> Any:
    """Random plain data of the kinds msgpack carries, nested a few levels."""
    pick = rng.integers(8 if depth < 3 else 6)
    if pick < 6:
        return WILD[rng.integers(len(WILD))]
    n = int(rng.integers(0, 5))
    if pick == 6:
        return [random_msgpack(rng, depth + 1) for _ in range(n)]
    return {f"k{i}": random_msgpack(rng, depth + 1) for i in range(n)}


def junk(cls: type[m.Message], rng: np.random.Generator) -> bytes:
    """One generated payload for a key carrying `cls`: random bytes, random msgpack, a map
    with the right field names and random values, a near-valid mutation, or a valid message
    of another type."""
    pick = rng.integers(5)
    if pick == 0:
        return rng.bytes(int(rng.integers(0, 200)))
    if pick == 1:
        return msgpack.packb(random_msgpack(rng), use_bin_type=True)
    if pick == 2:
        names = [f.name for f in dataclasses.fields(cls)]
        return msgpack.packb({n: random_msgpack(rng, 2) for n in names}, use_bin_type=True)
    if pick == 3:
        return mutated(cls, rng)
    other = m.ALL_MESSAGES[rng.integers(len(m.ALL_MESSAGES))]
    return random_message(other, rng).encode()


def within_declared_ranges(msg: m.Message) -> bool:
    """True when every field of a decoded message holds what its schema declares."""
    hints = typing.get_type_hints(type(msg))
    if any(len({len(getattr(msg, n)) for n in group}) > 1 for group in msg.SAME_LENGTH):
        return False
    for f in dataclasses.fields(msg):
        v, meta, tp = getattr(msg, f.name), f.metadata, hints[f.name]
        limits = meta.get("range") or meta.get("values")
        if tp is np.ndarray:
            if v.dtype.str != meta["dtype"] or v.ndim != len(meta["shape"]):
                return False
            if any(
                w == -1 and not meta["min_len"] <= n <= meta["max_len"]
                for w, n in zip(meta["shape"], v.shape, strict=True)
            ):
                return False
            if limits is not None and v.size and not (limits[0] <= v.min() <= v.max() <= limits[1]):
                return False
        elif tp is float or tp is int:
            if type(v) is not tp or not limits[0] <= v <= limits[1]:
                return False
        elif tp is str:
            if type(v) is not str or len(v) > meta.get("max_len", m.MAX_TEXT):
                return False
            if v not in meta.get("choices", (v,)):
                return False
        elif limits is not None and not all(limits[0] <= x <= limits[1] for x in v.values()):
            return False
    return True
