"""The recorder's pure parts and the log file format, without a bus."""

from __future__ import annotations

from pathlib import Path

import foxglove.messages as fm
import msgpack
import numpy as np
import pytest
from mcap.reader import make_reader
from recorder_support import clock, depth, imu

from services.recorder.core import (
    BoundedQueue,
    DropTracker,
    Sample,
    channel_encoding,
    numbered_path,
    read_stamp,
)
from services.recorder.writer import LogSet, McapFile
from shared import mcaplog
from shared.messages import Imu

MSGPACK_IMU = "application/msgpack;Imu"


def test_read_stamp_of_messages_and_junk() -> None:
    assert read_stamp(imu(1.25).encode()) == 1.25
    assert read_stamp(depth(3.5).encode()) == 3.5
    assert read_stamp(msgpack.packb({"a": [1, 2], "stamp": 2})) == 2.0
    for junk in (
        b"",
        b"\xc1garbage",
        msgpack.packb([1, 2]),
        msgpack.packb({"tick": 3}),
        msgpack.packb({"stamp": "x"}),
        msgpack.packb({"stamp": float("nan")}),
        msgpack.packb({"stamp": -1.0}),
        msgpack.packb({"stamp": True}),
        imu(1.0).encode()[:3],
    ):
        assert read_stamp(junk) is None, junk


def test_channel_encoding() -> None:
    assert channel_encoding(MSGPACK_IMU) == ("msgpack", "")
    assert channel_encoding("application/protobuf;foxglove.SceneUpdate") == (
        "protobuf",
        "foxglove.SceneUpdate",
    )
    assert channel_encoding("application/json") == ("json", "")
    assert channel_encoding("zenoh/bytes") == ("zenoh/bytes", "")


def test_numbered_path() -> None:
    assert numbered_path(Path("runs/a.mcap"), 7) == Path("runs/a_007.mcap")


def test_drop_tracker_counts_gaps_per_publisher() -> None:
    d = DropTracker()
    assert [d.see("k", "p1", sn) for sn in (5, 6, 9, 10)] == [0, 0, 2, 0]
    assert d.see("k", "p2", 0) == 0  # another publisher (a restart) starts its own count
    assert d.see("k", "p1", 8) == 0  # late or duplicate: no loss
    assert d.see("k", "p1", 12) == 1
    assert d.lost == {"k": 3}


def test_bounded_queue_refuses_beyond_its_bytes() -> None:
    q = BoundedQueue(max_bytes=10)
    s = Sample("k", "e", b"12345", 0)
    assert q.put(s) and q.put(s) and not q.put(s)
    assert q.take_all(0.0) == [s, s]
    assert q.bytes == 0 and q.peak_bytes == 10
    assert q.take_all(0.01) == []


def write_file(path: Path, n: int) -> None:
    f = McapFile(path, {"run_config": {"robot": "r"}})
    for i in range(n):
        f.write(Sample("hexapod/r/sensors/imu", MSGPACK_IMU, imu(i * 0.02).encode(), 10 + i))
    f.write(Sample("hexapod/r/raw", "zenoh/bytes", b"no stamp", 10 + n))
    f.close()


def test_file_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    write_file(path, 50)
    log = mcaplog.LogFile(path)
    recs = list(log.messages())
    assert log.complete
    imus = [r for r in recs if r.suffix == "sensors/imu"]
    assert [r.sequence for r in imus] == list(range(1, 51))
    assert [r.publish_time for r in imus] == [mcaplog.stamp_ns(i * 0.02) for i in range(50)]
    assert {r.message_encoding for r in imus} == {"msgpack"}
    assert imus[0].zenoh_encoding == MSGPACK_IMU
    raw = recs[-1]
    assert raw.publish_time == raw.log_time == 60 and raw.message_encoding == "zenoh/bytes"
    decoded = [msg for _, msg in log.decoded({"sensors/imu"})]
    assert isinstance(decoded[3], Imu) and decoded[3].stamp == pytest.approx(0.06)
    assert log.metadata() == {"run_config": {"robot": "r"}}
    assert log.channels() == {"hexapod/r/sensors/imu": MSGPACK_IMU, "hexapod/r/raw": "zenoh/bytes"}
    stats = log.statistics()
    assert stats is not None and stats.message_count == 51


def test_truncated_file_reads_a_prefix(tmp_path: Path) -> None:
    """A file cut anywhere reads as a prefix of the messages, never raises."""
    path = tmp_path / "a.mcap"
    f = McapFile(path, {})
    for i in range(300):
        f.write(Sample("hexapod/r/clock", "application/msgpack;Clock", clock(i).encode(), i))
        if i % 50 == 49:
            f.flush()
    f.close()
    data = path.read_bytes()
    full = [r.data for r in mcaplog.LogFile(path).messages()]
    assert len(full) == 300
    cut = tmp_path / "cut.mcap"
    counts = []
    for size in np.linspace(8, len(data) - 1, 60).astype(int):
        cut.write_bytes(data[:size])
        log = mcaplog.LogFile(cut)
        got = [r.data for r in log.messages()]
        assert got == full[: len(got)] and not log.complete
        counts.append(len(got))
    assert counts == sorted(counts) and counts[-1] == 300 and 0 < counts[len(counts) // 2] < 300
    assert log.statistics() is None  # no summary: channels come from a pass over the chunks
    assert log.channels() == {"hexapod/r/clock": "application/msgpack;Clock"}


def test_log_set_rotates_by_size(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    logs = LogSet(out, lambda i: {"recorder": {"file_index": str(i)}}, flush_s=0.0, max_bytes=1)
    for i in range(3):
        logs.write(Sample("hexapod/r/clock", "application/msgpack;Clock", clock(i).encode(), i))
        logs.tick()
    logs.close()
    files = sorted(tmp_path.glob("run_*.mcap"))
    assert [p.name for p in files] == [f"run_00{i}.mcap" for i in range(4)]
    per_file = [len(list(mcaplog.LogFile(p).messages())) for p in files]
    assert per_file == [1, 1, 1, 0]
    assert [mcaplog.LogFile(p).metadata()["recorder"]["file_index"] for p in files] == list("0123")


def test_foxglove_channels_carry_their_schema(tmp_path: Path) -> None:
    path = tmp_path / "viz.mcap"
    f = McapFile(path, {})
    tf = fm.FrameTransforms(transforms=[fm.FrameTransform(parent_frame_id="world")])
    f.write(
        Sample(
            "hexapod/r/viz/transforms",
            "application/protobuf;foxglove.FrameTransforms",
            tf.encode(),
            1,
        )
    )
    f.write(Sample("hexapod/r/viz/other", "application/protobuf;my.Unknown", b"\x08\x01", 2))
    f.close()
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    by_topic = {c.topic: c for c in summary.channels.values()}
    schema = summary.schemas[by_topic["hexapod/r/viz/transforms"].schema_id]
    assert (schema.name, schema.encoding) == ("foxglove.FrameTransforms", "protobuf")
    assert schema.data == bytes(fm.FrameTransforms.get_schema().data)
    assert by_topic["hexapod/r/viz/other"].schema_id == 0  # not a foxglove type: no schema
    assert by_topic["hexapod/r/viz/other"].message_encoding == "protobuf"
