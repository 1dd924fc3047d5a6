"""The MCAP run log: what `services/recorder` writes and how replay, report and metrics read it.

A log file holds one channel per bus key (topic = the full key `hexapod/<robot>/<suffix>`); the
channel metadata `zenoh_encoding` keeps the bus encoding, so a replay republishes the same
thing. Our msgpack messages have message encoding `msgpack` and no schema; Foxglove messages
(keys `viz/*`) are `protobuf` with the schema from the foxglove SDK. `log_time` is the wall
time of reception (ns), `publish_time` the message stamp (ns; the log time when a payload has
no stamp), `sequence` counts the messages of each channel from 1.

Metadata records (every file of a rotated set carries them all):

- `run_config`: `robot` (id), `config_yaml` (the loaded robot config: under a launcher, its
  run config), `set` (JSON list of the recorder's own `--set` overrides; a launcher passes
  none), `config_path` (what `--config` named, may be empty);
- `scenario`: `name`, `yaml` (only when the run had a scenario);
- `software`: `version`, `git`, `python`, `zenoh`, `mcap`;
- `recorder`: `file_index` (the file's number in its set), `started_ns` (wall time the file was
  opened), `session` (one id per recorder process: a new session in a set is a restart, the
  same session a rotation);
- `recorder_counters`: the recorder's counters (`recorded`, `dropped`, `bad_stamps`, ...) as
  decimal strings, written at every flush and at the end (the last one in a file counts).
- `foxglove_export`: `source` (the file it was exported from), `depth_hz`: only in a file that
  `hexapod export` wrote, whose `viz/*` were made from the recorded messages.

A recording is a numbered set: `run.mcap`, `run.1.mcap`, `run.2.mcap`, ... (`numbered_path`);
a recorder never opens an existing file for writing, so a restarted or rotating one writes
the next free number. `Recording` reads a set in order from its first path.

A recorder killed mid-run leaves a file without summary: `LogFile` reads it linearly up to its
last complete chunk and says so in `complete`. A chunk that does not decompress or fails its
CRC in the middle of a file is skipped and counted (`corrupt_chunks`); every such finding is a
one-line note in `problems`. A file that is not MCAP at all raises `LogError`.
"""

from __future__ import annotations

import functools
import os
import re
import struct
from collections.abc import Collection, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.summary import Summary

from shared import keys
from shared.messages import DecodeError
from shared.messages import Message as BusMessage
from shared.messages import decode as decode_message
from shared.safeyaml import one_line

MSGPACK = "msgpack"
PROTOBUF = "protobuf"
JSON = "json"
META_RUN_CONFIG = "run_config"
META_SCENARIO = "scenario"
META_SOFTWARE = "software"
META_RECORDER = "recorder"
META_RECORDER_COUNTERS = "recorder_counters"
META_EXPORT = "foxglove_export"
CHANNEL_ZENOH_ENCODING = "zenoh_encoding"

# What a file cut short by a crash raises at its incomplete tail (or a corrupt chunk anywhere).
_TRUNCATION_ERRORS = (McapError, struct.error, zstandard.ZstdError, ValueError, EOFError)


# bytes: no chunk the recorder writes (1 MiB chunks of messages under 1 MiB) comes near it; a
# damaged size field beyond it is a corrupt chunk, not an allocation of gigabytes.
MAX_CHUNK_BYTES = 256 * 1024 * 1024


class _BoundedReads:
    """A file whose reads never ask for more than it holds: a damaged length field inside a
    record made the reader allocate what it said (a flipped byte: MemoryError)."""

    def __init__(self, f: IO[bytes], size: int) -> None:
        self._f, self._size = f, size
        self._pos = f.tell()  # kept here: the reader reads in order, and tell() costs a call

    def read(self, n: int = -1) -> bytes:
        left = max(0, self._size - self._pos)
        data = self._f.read(left if n < 0 else min(n, left))
        self._pos += len(data)
        return data


class LogError(ValueError):
    """A file that is no readable recording; the message is one line naming the file."""


def numbered_path(first: str | Path, index: int) -> Path:
    """File `index` of the set that starts at `first`: `run.mcap`, `run.1.mcap`, ..."""
    first = Path(first)
    return first if index == 0 else first.with_name(f"{first.stem}.{index}{first.suffix}")


def set_paths(first: str | Path) -> list[Path]:
    """The existing files of the set that starts at `first`, in number order."""
    first = Path(first)
    pattern = re.compile(rf"{re.escape(first.stem)}\.([1-9][0-9]{{0,8}}){re.escape(first.suffix)}")
    numbered = []
    if first.parent.is_dir():
        for p in first.parent.iterdir():
            match = pattern.fullmatch(p.name)
            if match:
                numbered.append((int(match.group(1)), p))
    return ([first] if first.exists() else []) + [p for _, p in sorted(numbered)]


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


@dataclass
class Findings:
    """What a pass over a file's messages found."""

    complete: bool = False  # the footer was read: the recorder finished the file
    corrupt_chunks: int = 0
    problems: list[str] = field(default_factory=list)  # one line each, naming the file


class LogFile:
    """Reads a log in file order (the recorder writes in order of reception), complete or cut
    short by a crash; `complete`, `corrupt_chunks` and `problems` tell what the last pass
    over the messages found (`complete` is False for a file that has no footer)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.findings = Findings()

    @property
    def complete(self) -> bool:
        return self.findings.complete

    @property
    def corrupt_chunks(self) -> int:
        return self.findings.corrupt_chunks

    @property
    def problems(self) -> list[str]:
        return self.findings.problems

    def _open(self) -> IO[bytes]:
        try:
            return open(self.path, "rb")  # the callers close it
        except OSError as exc:
            raise LogError(f"{self.path}: {exc.strerror or exc}") from None

    def _records(self, emit_chunks: bool) -> Iterator[Any]:
        with self._open() as f:
            yield from self._records_of(f, emit_chunks)

    def _records_of(self, f: IO[bytes], emit_chunks: bool) -> Iterator[Any]:
        """Records in file order; a pass that opens the chunks (`emit_chunks` False) updates
        the findings."""
        found = Findings()
        if not emit_chunks:
            self.findings = found
        size = os.fstat(f.fileno()).st_size
        records = StreamReader(_BoundedReads(f, size), emit_chunks=True).records
        first = True
        while True:
            try:
                record = next(records)
            except StopIteration:
                found.complete = True  # the reader stops only after the footer and magic
                return
            except _TRUNCATION_ERRORS as exc:
                if first:
                    what = "an empty file" if size == 0 else "not an MCAP file"
                    raise LogError(f"{self.path}: {what} ({_reason(exc)})") from None
                self._note_bad_tail(found, f.tell(), size, exc)
                return  # the incomplete tail of a crashed recording, or unreadable framing
            first = False
            if not isinstance(record, Chunk) or emit_chunks:
                yield record
                continue
            try:
                if record.uncompressed_size > MAX_CHUNK_BYTES:
                    raise ValueError(f"a chunk of {record.uncompressed_size} bytes")
                inner = breakup_chunk(record, validate_crc=True)
            except _TRUNCATION_ERRORS as exc:
                if f.tell() >= size:
                    self._note_bad_tail(found, f.tell(), size, exc)
                    return
                found.corrupt_chunks += 1
                found.problems.append(
                    f"{self.path}: skipped a corrupt chunk before byte {f.tell()} ({_reason(exc)})"
                )
                continue
            yield from inner

    def _note_bad_tail(self, found: Findings, position: int, size: int, exc: Exception) -> None:
        if position >= size:
            found.problems.append(
                f"{self.path}: ends early (a crashed recording); read up to its last chunk"
            )
        else:
            found.corrupt_chunks += 1
            found.problems.append(
                f"{self.path}: unreadable from byte {position} of {size} "
                f"({_reason(exc)}); read up to there"
            )

    def _summary(self) -> Summary | None:
        with self._open() as f:
            try:
                return make_reader(f).get_summary()
            except (*_TRUNCATION_ERRORS, OSError):  # OSError: a seek before a short file's start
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
        orphans = 0  # messages whose channel was lost (in a corrupt chunk)
        for record in self._records(emit_chunks=False):
            if isinstance(record, Schema):
                schemas[record.id] = record.name
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                ch = channels.get(record.channel_id)
                orphans += ch is None
                if ch is None or (topics is not None and ch.topic not in topics):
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
        if orphans:
            self.findings.problems.append(
                f"{self.path}: skipped {orphans} messages of channels it does not declare"
            )

    def metadata(self) -> dict[str, dict[str, str]]:
        """The metadata records by name, the last of each name: a finished file's through its
        summary's index, a crashed one's by a pass that skips the chunks (not decompressed)."""
        out: dict[str, dict[str, str]] = {}
        for record in self._indexed_metadata() or self._records(emit_chunks=True):
            if isinstance(record, Metadata):
                out[record.name] = dict(record.metadata)
        return out

    def _indexed_metadata(self) -> list[Metadata] | None:
        """The metadata records in file order from the summary's index (None without one)."""
        with self._open() as f:
            try:
                reader = make_reader(f)
                if reader.get_summary() is None:
                    return None
                return list(reader.iter_metadata())
            except (*_TRUNCATION_ERRORS, OSError):  # as in `_summary`
                return None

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


class Recording:
    """A numbered set of log files read as one, from the path of its first file (what the
    user typed): messages in file order, the first file's metadata, the set's problems."""

    def __init__(self, first: str | Path) -> None:
        self.path = Path(first)
        paths = set_paths(self.path)
        if not paths or paths[0] != self.path:
            raise LogError(f"{self.path}: no such file")
        # A later file left empty by a recorder that died as it started holds nothing.
        self._empty = [p for p in paths[1:] if _size(p) == 0]
        self.files = [LogFile(p) for p in paths if p not in self._empty]
        numbers = [number_of(self.path, p) for p in paths]
        self._missing = sorted(set(range(max(numbers) + 1)) - set(numbers))

    @property
    def complete(self) -> bool:
        """Every file of the set was finished (read them first)."""
        return all(f.complete for f in self.files)

    @property
    def corrupt_chunks(self) -> int:
        return sum(f.corrupt_chunks for f in self.files)

    @property
    def problems(self) -> list[str]:
        gaps = [f"{numbered_path(self.path, i)}: missing from the set" for i in self._missing]
        empty = [
            f"{p}: an empty file (its recorder died as it started); skipped" for p in self._empty
        ]
        return gaps + empty + [p for f in self.files for p in f.problems]

    def notes(self) -> list[str]:
        """What a reader tells the user after reading the messages: the files of a set of
        more than one, and the problems found."""
        names = ", ".join(f.path.name for f in self.files)
        return ([f"read {len(self.files)} files: {names}"] if len(self.files) > 1 else []) + (
            self.problems
        )

    def messages(self, topics: Collection[str] | None = None) -> Iterator[Record]:
        for f in self.files:
            yield from f.messages(topics)

    def decoded(self, suffixes: Collection[str] | None = None) -> Iterator[tuple[Record, Any]]:
        for f in self.files:
            yield from f.decoded(suffixes)

    def metadata(self) -> dict[str, dict[str, str]]:
        """The first file's metadata (the run's config, scenario and software)."""
        return self.files[0].metadata()

    def file_metadata(self) -> list[dict[str, dict[str, str]]]:
        """Each file's metadata, in set order."""
        return [f.metadata() for f in self.files]

    def channels(self) -> dict[str, str]:
        out: dict[str, str] = {}
        for f in self.files:
            out.update(f.channels())
        return out

    def span(self) -> tuple[int, int, int] | None:
        """(messages, first and last log time in ns) from the files' summaries; None when a
        file has none (a crashed recording)."""
        stats = [f.statistics() for f in self.files]
        if any(s is None for s in stats):
            return None
        count = sum(s.message_count for s in stats)  # type: ignore[union-attr]
        counted = [s for s in stats if s is not None and s.message_count]
        if not counted:
            return (0, 0, 0)
        start = min(s.message_start_time for s in counted)
        return (count, start, max(s.message_end_time for s in counted))


def _size(path: Path) -> int | None:
    try:
        return path.stat().st_size
    except OSError:
        return None


def number_of(first: Path, path: Path) -> int:
    """The number of file `path` in the set that starts at `first` (`numbered_path`)."""
    return 0 if path == first else int(path.name[len(first.stem) + 1 : -len(first.suffix) or None])


def _reason(exc: BaseException) -> str:
    """A reader library's error on one line (`one_line`), its type where it says nothing."""
    return one_line(str(exc) or type(exc).__name__, 120)


@functools.lru_cache(maxsize=1024)  # a log has a few dozen topics and thousands of messages
def _topic_spec(topic: str) -> keys.KeySpec | None:
    """`keys.spec_for` of a logged topic, under the robot id it names."""
    robot = topic.split("/", 2)[1] if topic.count("/") >= 2 else ""
    return keys.spec_for(topic, robot)


def decode_record(rec: Record) -> BusMessage | None:
    """The bus message of a msgpack record, or None (unknown key or malformed payload)."""
    spec = _topic_spec(rec.topic)
    if spec is None:
        return None
    try:
        return decode_message(spec.message, rec.data)
    except DecodeError:
        return None
