"""The recorder process over a real Zenoh hub: what it writes, SIGTERM, SIGKILL, rotation."""

from __future__ import annotations

import itertools
import json
import os
import resource
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import msgpack
import pytest
import yaml
from recorder_support import ROOT, StatusWatch, clock, depth, imu, start_service, wait_until

from shared import mcaplog
from shared.runtime import SEQUENCE, Node

SCENARIO = """name: tiny
duration_s: 5
terrain: []
waypoints: [[0, 0], [1, 0]]
"""


def start_recorder(env: dict[str, str], node: Node, watch: StatusWatch, *args: str):  # type: ignore[no-untyped-def]
    proc = start_service(env, "recorder", *args)
    watch.wait("recorder")  # its status comes after its subscriber is declared
    return proc


def test_records_every_key_and_finishes_on_sigterm(
    bus_env: dict[str, str], node: Node, tmp_path: Path
) -> None:
    out = tmp_path / "run.mcap"
    scenario = tmp_path / "tiny.yaml"
    scenario.write_text(SCENARIO)
    watch = StatusWatch(node)
    proc = start_recorder(
        bus_env, node, watch, "--out", str(out), "--scenario", str(scenario),
        "--set", "gait.step_size_m=0.08",
    )  # fmt: skip
    imu_out, clock_out, depth_out = (
        node.publisher(k) for k in ("sensors/imu", "clock", "sensors/depth")
    )
    n = 200
    for k in range(n):
        imu_out.put(imu(k * 0.02))
        clock_out.put(clock(k))
        if k % 20 == 0:
            depth_out.put(depth(k * 0.02))
        time.sleep(0.001)  # a burst, yet not beyond what the bus takes without dropping
    raw_key = f"hexapod/{node.robot}/debug/raw"
    node.session.put(raw_key, b"\x01 not msgpack")
    node.session.put(raw_key, msgpack.packb({"tick": 1}), encoding="application/msgpack")
    # The statuses of every node are recorded too (20 a second while one starts): this count is
    # reached before the last samples are written, so the counters are read from the finished file.
    watch.wait("recorder", lambda s: s.counters.get("recorded", 0) >= 2 * n + 10 + 2)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(10) == 0

    log = mcaplog.LogFile(out)
    counters = log.metadata()[mcaplog.META_RECORDER_COUNTERS]
    assert counters.get("dropped", "0") == "0"
    assert counters["no_stamp"] == "2"
    recs = list(log.messages())
    assert log.complete
    by_topic: dict[str, list[mcaplog.Record]] = {}
    for r in recs:
        by_topic.setdefault(r.topic, []).append(r)
    prefix = f"hexapod/{node.robot}/"
    topics = {prefix + s for s in ("sensors/imu", "clock", "sensors/depth", "debug/raw")}
    assert topics <= set(by_topic)
    assert f"{prefix}status/recorder" in by_topic  # status keys are recorded too
    for suffix, count, period in (
        ("sensors/imu", n, 1),
        ("clock", n, 1),
        ("sensors/depth", 10, 20),
    ):
        got = by_topic[prefix + suffix]
        assert len(got) == count, [r.publish_time for r in got]
        assert [r.publish_time for r in got] == [
            mcaplog.stamp_ns(k * period * 0.02) for k in range(count)
        ]
        assert [r.sequence for r in got] == list(range(1, count + 1))
        assert {r.message_encoding for r in got} == {"msgpack"} and not got[0].schema_name
    raw = by_topic[prefix + "debug/raw"]
    assert [r.publish_time == r.log_time for r in raw] == [True, True]
    assert all(a.log_time <= b.log_time for a, b in itertools.pairwise(recs))

    with open(out, "rb") as f:  # the finished file has a summary with one channel per key
        from mcap.reader import make_reader

        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count == len(recs)
    assert sorted(c.topic for c in summary.channels.values()) == sorted(by_topic)

    meta = log.metadata()
    run = meta["run_config"]
    assert run["robot"] == node.robot and json.loads(run["set"]) == ["gait.step_size_m=0.08"]
    assert yaml.safe_load(run["config_yaml"])["gait"]["step_size_m"] == 0.08
    assert meta["scenario"] == {"name": "tiny", "yaml": SCENARIO}
    assert meta["software"]["version"] and meta["software"]["zenoh"] == "1.10.2"


@pytest.mark.wall_clock
def test_sigkill_loses_at_most_a_second(
    bus_env: dict[str, str], node: Node, tmp_path: Path
) -> None:
    out = tmp_path / "killed.mcap"
    watch = StatusWatch(node)
    proc = start_recorder(bus_env, node, watch, "--out", str(out))
    pub = node.publisher("sensors/imu")
    sent: list[float] = []  # wall time of each put; message k has stamp k * 0.01
    t_end = time.monotonic() + 2.5
    while time.monotonic() < t_end:
        pub.put(imu(len(sent) * 0.01))
        sent.append(time.monotonic())
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    killed_at = time.monotonic()
    proc.wait(10)

    log = mcaplog.LogFile(out)
    got = [r.publish_time for r in log.messages({f"hexapod/{node.robot}/sensors/imu"})]
    assert not log.complete
    assert got == [mcaplog.stamp_ns(k * 0.01) for k in range(len(got))]  # a clean prefix
    lost_since = sent[len(got)] if len(got) < len(sent) else killed_at
    assert killed_at - lost_since <= 1.0, f"lost the last {killed_at - lost_since:.2f} s"
    assert log.metadata()["run_config"]["robot"] == node.robot


def test_rotates_by_time_into_numbered_files(
    bus_env: dict[str, str], node: Node, tmp_path: Path
) -> None:
    out = tmp_path / "rot.mcap"
    watch = StatusWatch(node)
    proc = start_recorder(
        bus_env, node, watch, "--out", str(out), "--max-seconds", "0.4", "--flush-s", "0.1"
    )
    pub = node.publisher("clock")
    for k in range(120):
        pub.put(clock(k))
        time.sleep(0.01)
    wait_until(lambda: (s := watch.latest["recorder"]).counters.get("recorded", 0) >= 120 and s)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(10) == 0

    files = mcaplog.set_paths(out)
    assert len(files) >= 3 and files[0] == out
    ticks = []
    for i, p in enumerate(files):
        log = mcaplog.LogFile(p)
        for _, msg in log.decoded({"clock"}):
            ticks.append(msg.tick)
        assert log.complete and log.metadata()["recorder"]["file_index"] == str(i)
    assert ticks == list(range(120))


def test_counts_samples_lost_on_the_bus(
    bus_env: dict[str, str], node: Node, tmp_path: Path
) -> None:
    """Gaps in a publisher's sequence numbers are reported as dropped."""
    watch = StatusWatch(node)
    out = tmp_path / "d.mcap"
    proc = start_recorder(bus_env, node, watch, "--out", str(out))
    pub = node.session.declare_publisher(f"hexapod/{node.robot}/clock")
    for sn in (0, 1, 2, 5, 6, 10, 2**60, 11, 12):  # 2**60: forged, or a restart: no drops
        pub.put(clock(sn % 100).encode(), attachment=SEQUENCE.pack(7, sn))
    key = f"hexapod/{node.robot}/clock"
    # Waited for by what the last samples change: recorded statuses count towards `recorded`.
    status = watch.wait("recorder", lambda s: s.details.get("dropped_by_key", {}).get(key, 0) >= 5)
    proc.terminate()
    assert proc.wait(10) == 0
    assert status.details["dropped_by_key"] == {key: 5}
    counters = mcaplog.LogFile(out).metadata()[mcaplog.META_RECORDER_COUNTERS]
    assert counters["dropped"] == counters["dropped_bus"] == "5"
    assert counters["sequence_epochs"] == "2"


def test_a_restart_writes_the_next_file_of_the_set(
    bus_env: dict[str, str], node: Node, tmp_path: Path
) -> None:
    """Defect 2: a restarted recorder opened `--out` with "wb" and erased the recording."""
    out = tmp_path / "run.mcap"
    watch = StatusWatch(node)
    pub = node.publisher("clock")
    sessions = []
    for attempt in range(3):
        watch.latest.clear()
        proc = start_recorder(bus_env, node, watch, "--out", str(out), "--flush-s", "0.1")
        for k in range(20 * attempt, 20 * attempt + 20):
            pub.put(clock(k))
        watch.wait("recorder", lambda s: s.counters.get("recorded", 0) >= 20)
        time.sleep(0.3)  # two flushes
        proc.send_signal(signal.SIGKILL if attempt < 2 else signal.SIGTERM)
        proc.wait(10)
        sessions.append(mcaplog.numbered_path(out, attempt))
    rec = mcaplog.Recording(out)
    assert [f.path for f in rec.files] == sessions
    assert [msg.tick for _, msg in rec.decoded({"clock"})] == list(range(60))
    assert [f.complete for f in rec.files] == [False, False, True]
    meta = rec.file_metadata()
    assert [m["recorder"]["file_index"] for m in meta] == ["0", "1", "2"]
    assert len({m["recorder"]["session"] for m in meta}) == 3
    assert int(meta[2]["recorder_counters"]["recorded"]) >= 20


def test_a_bad_stamp_is_recorded_at_its_log_time_and_counted(
    bus_env: dict[str, str], node: Node, tmp_path: Path
) -> None:
    """Defect 3: one message stamped 1e18 killed the recorder (MCAP's uint64 ns overflow)."""
    out = tmp_path / "s.mcap"
    watch = StatusWatch(node)
    proc = start_recorder(bus_env, node, watch, "--out", str(out))
    key = f"hexapod/{node.robot}/sensors/imu"
    bad = [1e18, -1.0, float("nan"), "x"]
    for stamp in [0.5, *bad, 1.0]:
        node.session.put(key, msgpack.packb({"stamp": stamp}), encoding="application/msgpack;Imu")
    watch.wait("recorder", lambda s: s.counters.get("bad_stamps", 0) >= 1)
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(10) == 0
    stderr = proc.stderr.read().decode()
    assert mcaplog.LogFile(out).metadata()[mcaplog.META_RECORDER_COUNTERS]["bad_stamps"] == "4"
    assert "bad stamp on " + key in stderr  # rate-limited: the first one at least
    recs = list(mcaplog.LogFile(out).messages({key}))
    assert [msgpack.unpackb(r.data)["stamp"] for r in recs][-1] == 1.0 and len(recs) == 6
    assert recs[0].publish_time == 500_000_000 and recs[-1].publish_time == 10**9
    assert all(r.publish_time == r.log_time for r in recs[1:5])


def limit_file_size(max_bytes: int) -> Callable[[], None]:
    """A preexec_fn: files the child writes may not grow beyond `max_bytes` (EFBIG, as a
    full disk gives ENOSPC: a write error at an arbitrary point of the file)."""

    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # an error, not a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))

    return apply


def test_a_write_error_ends_the_recorder_in_one_line(
    bus_env: dict[str, str], node: Node, tmp_path: Path
) -> None:
    """Defect 6: on a full disk the close hook raised again and the recorder hung."""
    out = tmp_path / "full.mcap"
    watch = StatusWatch(node)
    proc = subprocess.Popen(
        [sys.executable, "-m", "services.recorder", "--out", str(out), "--flush-s", "0.1"],
        env=bus_env,
        cwd=ROOT,
        stderr=subprocess.PIPE,
        preexec_fn=limit_file_size(600_000),
    )
    watch.wait("recorder")
    key = f"hexapod/{node.robot}/debug/blob"
    for k in range(40):  # 100 kB each, incompressible
        blob = msgpack.packb({"stamp": k * 0.1, "blob": os.urandom(100_000)})
        node.session.put(key, blob, encoding="application/msgpack")
        time.sleep(0.05)
        if proc.poll() is not None:
            break
    assert proc.wait(10) == 1
    lines = proc.stderr.read().decode().strip().splitlines()
    assert "Traceback" not in "\n".join(lines)
    assert lines[-1].startswith(f"recorder: writing {out} failed: [Errno 27] File too large")
    got = list(mcaplog.LogFile(out).messages())  # what was flushed before the error
    assert 0 < len(got) < 40
