"""Our bus messages as schemaless JSON, for Foxglove: it decodes protobuf, JSON, FlatBuffers,
ROS 1 and CDR channels, never msgpack, so a msgpack key shows in no panel; its JSON copy under
`viz/json/<suffix>` shows in Raw Messages, Plot, State Transitions and Table (docs/foxglove.md)."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np

from shared import keys
from shared.messages import Message

JSON_PREFIX = "json/"  # viz/json/<suffix>: the JSON copy of key <suffix>
JSON_ENCODING = "application/json"  # on the bus; the recorder's channel: json, no schema
# Keys not copied: an image is no plot (viz/depth shows it).
NOT_COPIED = ("sensors/depth",)


def json_topic(suffix: str) -> str:
    """The viz topic of the JSON copy of key `suffix` (`status/*` keys included)."""
    return f"{JSON_PREFIX}{suffix}"


def copied(suffix: str) -> bool:
    return suffix not in NOT_COPIED and not suffix.startswith(f"{keys.VIZ}/")


def _plain(value: Any) -> Any:
    """A field as JSON has it: arrays as (nested) lists, a non-finite number as null."""
    if isinstance(value, np.ndarray):  # finite ones as they are: per element is the cost
        finite = value.dtype.kind != "f" or bool(np.isfinite(value).all())
        return value.tolist() if finite else _plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def plain_json(msg: Message) -> bytes:
    """`msg`'s fields as one JSON object (UTF-8), in field order."""
    fields = {f.name: _plain(getattr(msg, f.name)) for f in dataclasses.fields(msg)}
    return json.dumps(fields, allow_nan=False, separators=(",", ":")).encode()
