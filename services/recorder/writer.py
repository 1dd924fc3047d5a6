"""MCAP files of the log set: channels on first use, chunked zstd, timed flushes, rotation."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

import foxglove.messages
from mcap.writer import CompressionType, Writer

from services.recorder.core import Sample, channel_encoding, numbered_path, read_stamp
from shared import mcaplog

CHUNK_SIZE = 1024 * 1024


class McapFile:
    """One file: a channel per key, a sequence per channel, every flush on disk (fsync)."""

    def __init__(self, path: Path, metadata: dict[str, dict[str, str]]) -> None:
        self.path = path
        self._f = open(path, "wb")  # noqa: SIM115 (open for the life of the file)
        self._w = Writer(self._f, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self._w.start(library="hexapod-recorder")
        for name, data in metadata.items():
            self._w.add_metadata(name, data)
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self.started = time.monotonic()
        self.flush()  # the header and metadata survive even a crash in the first second

    def _channel(self, key: str, zenoh_encoding: str) -> int:
        ch = self._channels.get(key)
        if ch is None:
            encoding, schema = channel_encoding(zenoh_encoding)
            schema_id = self._schema(schema)
            meta = {mcaplog.CHANNEL_ZENOH_ENCODING: zenoh_encoding}
            ch = self._channels[key] = self._w.register_channel(key, encoding, schema_id, meta)
            self._sequence[ch] = 0
        return ch

    def _schema(self, name: str) -> int:
        """The id of a Foxglove protobuf schema (so its panels decode viz/* without help);
        0, no schema, for any other name."""
        sid = self._schemas.get(name)
        if sid is None:
            message = getattr(foxglove.messages, name.removeprefix("foxglove."), None)
            if not name.startswith("foxglove.") or not hasattr(message, "get_schema"):
                return 0
            schema = message.get_schema()
            sid = self._w.register_schema(schema.name, schema.encoding, bytes(schema.data))
            self._schemas[name] = sid
        return sid

    def write(self, s: Sample) -> bool:
        """Add one message; False if its payload had no valid stamp (publish time = log time)."""
        ch = self._channel(s.key, s.zenoh_encoding)
        msgpack = s.zenoh_encoding.startswith("application/msgpack")
        stamp = read_stamp(s.payload) if msgpack else None
        publish_time = s.log_time if stamp is None else mcaplog.stamp_ns(stamp)
        self._sequence[ch] += 1
        self._w.add_message(ch, s.log_time, s.payload, publish_time, self._sequence[ch])
        return stamp is not None

    def flush(self) -> None:
        self._w.flush()
        os.fsync(self._f.fileno())

    def size(self) -> int:
        return self._f.tell()

    def close(self) -> None:
        self._w.finish()
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()


class LogSet:
    """The log: one file, or numbered files rotated by size or age; flushed every `flush_s`
    so a killed recorder loses at most that much."""

    def __init__(
        self,
        out: Path,
        metadata: Callable[[int], dict[str, dict[str, str]]],
        *,
        flush_s: float,
        max_bytes: int | None = None,
        max_seconds: float | None = None,
    ) -> None:
        self.out = out
        self._metadata = metadata
        self._flush_s = flush_s
        self._max_bytes = max_bytes
        self._max_seconds = max_seconds
        self.index = 0
        self.file = self._open()
        self._last_flush = time.monotonic()

    @property
    def rotating(self) -> bool:
        return self._max_bytes is not None or self._max_seconds is not None

    def _open(self) -> McapFile:
        path = numbered_path(self.out, self.index) if self.rotating else self.out
        return McapFile(path, self._metadata(self.index))

    def write(self, s: Sample) -> bool:
        return self.file.write(s)

    def tick(self) -> None:
        """Flush when due, then rotate if the file is full or old enough (so a file may
        exceed `max_bytes` by what one flush period brings)."""
        now = time.monotonic()
        if now - self._last_flush < self._flush_s:
            return
        self.file.flush()
        self._last_flush = now
        full = self._max_bytes is not None and self.file.size() >= self._max_bytes
        old = self._max_seconds is not None and now - self.file.started >= self._max_seconds
        if full or old:
            self.file.close()
            self.index += 1
            self.file = self._open()

    def close(self) -> None:
        self.file.close()
