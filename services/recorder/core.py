"""The recorder's pure parts: stamps, channel encodings, drop counting, the write queue."""

from __future__ import annotations

import collections
import io
import math
import threading
from dataclasses import dataclass
from pathlib import Path

import msgpack

from shared import mcaplog


@dataclass(frozen=True)
class Sample:
    """One received sample, as the Zenoh callback hands it to the writer thread."""

    key: str
    zenoh_encoding: str
    payload: bytes
    log_time: int


def read_stamp(payload: bytes) -> float | None:
    """The `stamp` field of a msgpack map, or None. Only the fields up to `stamp` are
    unpacked (it comes first in our messages), so a depth image costs no more than an IMU."""
    unpacker = msgpack.Unpacker(io.BytesIO(payload), raw=False, read_size=256)
    try:
        for _ in range(unpacker.read_map_header()):
            if unpacker.unpack() == "stamp":
                stamp = unpacker.unpack()
                valid = isinstance(stamp, (int, float)) and not isinstance(stamp, bool)
                return float(stamp) if valid and math.isfinite(stamp) and stamp >= 0 else None
            unpacker.skip()
    except (ValueError, msgpack.UnpackException, msgpack.OutOfData):
        return None
    return None


def channel_encoding(zenoh_encoding: str) -> tuple[str, str]:
    """(MCAP message encoding, schema name or "") of a bus encoding like
    `application/msgpack;Imu` or `application/protobuf;foxglove.SceneUpdate`."""
    base, _, schema = zenoh_encoding.partition(";")
    if base == "application/protobuf":
        return mcaplog.PROTOBUF, schema
    if base == "application/json":
        return mcaplog.JSON, ""
    if base == "application/msgpack":
        return mcaplog.MSGPACK, ""
    return base, ""  # not ours: kept under its bus encoding, without a schema


def numbered_path(out: Path, index: int) -> Path:
    """`run.mcap` -> `run_000.mcap`, the files of a rotated log set."""
    return out.with_name(f"{out.stem}_{index:03d}{out.suffix}")


class DropTracker:
    """Counts samples lost on the bus from gaps in each publisher's sequence numbers."""

    def __init__(self) -> None:
        self._next: dict[tuple[str, str], int] = {}
        self.lost: collections.Counter[str] = collections.Counter()

    def see(self, key: str, source: str, sn: int) -> int:
        """Record sample `sn` of publisher `source` on `key`; return how many it skipped.
        The first sample of a publisher counts nothing: what came before it is unknown."""
        expected = self._next.get((key, source))
        self._next[(key, source)] = max(sn + 1, expected or 0)
        if expected is None or sn <= expected:
            return 0
        self.lost[key] += sn - expected
        return sn - expected


class BoundedQueue:
    """A FIFO bounded in payload bytes: `put` never blocks, it refuses what does not fit."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self.bytes = 0
        self.peak_bytes = 0
        self._items: collections.deque[Sample] = collections.deque()
        self._cond = threading.Condition()

    def put(self, item: Sample) -> bool:
        with self._cond:
            if self.bytes + len(item.payload) > self.max_bytes:
                return False
            self._items.append(item)
            self.bytes += len(item.payload)
            self.peak_bytes = max(self.peak_bytes, self.bytes)
            self._cond.notify()
            return True

    def take_all(self, timeout_s: float) -> list[Sample]:
        """Everything queued, waiting at most `timeout_s` for the first item."""
        with self._cond:
            if not self._items:
                self._cond.wait(timeout_s)
            items = list(self._items)
            self._items.clear()
            self.bytes = 0
            return items
