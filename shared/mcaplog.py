"""The MCAP run log: what `services/recorder` writes and how replay, report and metrics read it.

A log file holds one channel per bus key (topic = the full key `hexapod/<robot>/<suffix>`); the
channel metadata `zenoh_encoding` keeps the bus encoding, so a replay republishes the same
thing. Our msgpack messages have message encoding `msgpack` and no schema; Foxglove messages
(keys `viz/*`) are `protobuf` with the schema from the foxglove SDK. `log_time` is the wall
time of reception (ns), `publish_time` the message stamp (ns; the log time when a payload has
no stamp), `sequence` counts the messages of each channel from 1.

Metadata records (every file of a rotated set carries them all):

- `run_config`: `robot` (id), `config_yaml` (the loaded robot config), `set` (JSON list of the
  `--set` overrides), `config_path` (what `--config` named, may be empty);
- `scenario`: `name`, `yaml` (only when the run had a scenario);
- `software`: `version`, `git`, `python`, `zenoh`, `mcap`;
- `recorder`: `file_index`, `started_ns`.

A recorder killed mid-run leaves a file without summary: `LogFile` reads it linearly up to its
last complete chunk and says so in `complete`.
"""

from __future__ import annotations

import struct
from collections.abc import Collection, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader
from mcap.summary import Summary

from shared import keys
from shared.messages import DecodeError
from shared.messages import Message as BusMessage
from shared.messages import decode as decode_message

MSGPACK = "msgpack"
PROTOBUF = "protobuf"
JSON = "json"
META_RUN_CONFIG = "run_config"
META_SCENARIO = "scenario"
META_SOFTWARE = "software"
META_RECORDER = "recorder"
CHANNEL_ZENOH_ENCODING = "zenoh_encoding"

# What a file cut short by a crash raises at its incomplete tail.
_TRUNCATION_ERRORS = (McapError, struct.error, zstandard.ZstdError, ValueError)


def stamp_ns(stamp: float) -> int:
    """A message stamp (s) as an MCAP time (ns)."""
    return round(stamp * 1e9)


def suffix_of(topic: str) -> str:
    """`hexapod/<robot>/sensors/imu` -> `sensors/imu`."""
    return topic.split("/", 2)[2] if topic.count("/") >= 2 else topic


@dataclass(frozen=True)
class Record:
    """One logged message with its channel's description."""

    topic: str
    message_encoding: str
    schema_name: str
    zenoh_encoding: str
    log_time: int
    publish_time: int
    sequence: int
    data: bytes

    @property
    def suffix(self) -> str:
        return suffix_of(self.topic)


class LogFile:
    """Reads a log in file order (the recorder writes in order of reception), complete or cut
    short by a crash; `complete` is False after reading a file that has no footer."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.complete = False

    def _records(self, emit_chunks: bool) -> Iterator[Any]:
        with open(self.path, "rb") as f:
            yield from self._records_of(f, emit_chunks)

    def _records_of(self, f: IO[bytes], emit_chunks: bool) -> Iterator[Any]:
        self.complete = False
        records = StreamReader(f, emit_chunks=emit_chunks).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                self.complete = True  # the reader stops only after the footer and magic
                return
            except _TRUNCATION_ERRORS:
                return  # the incomplete tail of a crashed recording
            yield record

    def _summary(self) -> Summary | None:
        with open(self.path, "rb") as f:
            try:
                return make_reader(f).get_summary()
            except _TRUNCATION_ERRORS:
                return None  # a crashed recording has none

    def statistics(self) -> Statistics | None:
        """The summary statistics of a finished file; None for a crashed recording."""
        summary = self._summary()
        return None if summary is None else summary.statistics

    def channels(self) -> dict[str, str]:
        """Topic -> bus encoding of every channel (from the summary, else a pass over the file)."""
        summary = self._summary()
        if summary is not None:
            found: Iterable[Channel] = summary.channels.values()
        else:
            found = (r for r in self._records(emit_chunks=False) if isinstance(r, Channel))
        return {c.topic: c.metadata.get(CHANNEL_ZENOH_ENCODING, "") for c in found}

    def messages(self, topics: Collection[str] | None = None) -> Iterator[Record]:
        """Every message (of `topics`, full keys, if given) in file order."""
        schemas: dict[int, str] = {}
        channels: dict[int, Channel] = {}
        for record in self._records(emit_chunks=False):
            if isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                ch = channels[record.channel_id]
                if topics is not None and ch.topic not in topics:
                    continue
                yield Record(
                    topic=ch.topic,
                    message_encoding=ch.message_encoding,
                    schema_name=schemas.get(ch.schema_id, ""),
                    zenoh_encoding=ch.metadata.get(CHANNEL_ZENOH_ENCODING, ""),
                    log_time=record.log_time,
                    publish_time=record.publish_time,
                    sequence=record.sequence,
                    data=record.data,
                )

    def metadata(self) -> dict[str, dict[str, str]]:
        """The metadata records by name (chunks are skipped, not decompressed)."""
        out: dict[str, dict[str, str]] = {}
        for record in self._records(emit_chunks=True):
            if isinstance(record, Metadata):
                out[record.name] = dict(record.metadata)
        return out

    def decoded(self, suffixes: Collection[str] | None = None) -> Iterator[tuple[Record, Any]]:
        """(record, message) for our msgpack messages (of those key suffixes, if given);
        payloads that do not decode as their key's message type are skipped."""
        for rec in self.messages():
            if rec.message_encoding != MSGPACK:
                continue
            suffix = rec.suffix
            if suffixes is not None and suffix not in suffixes:
                continue
            msg = decode_record(rec)
            if msg is not None:
                yield rec, msg


def decode_record(rec: Record) -> BusMessage | None:
    """The bus message of a msgpack record, or None (unknown key or malformed payload)."""
    robot = rec.topic.split("/", 2)[1] if rec.topic.count("/") >= 2 else ""
    spec = keys.spec_for(rec.topic, robot)
    if spec is None:
        return None
    try:
        return decode_message(spec.message, rec.data)
    except DecodeError:
        return None
