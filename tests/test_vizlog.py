"""`hexapod export` and the run's recording: the Foxglove channels made offline from the
recorded messages, every recorded message kept as it was, the same bytes on every export."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import foxglove.messages
import numpy as np
import yaml
from mcap.reader import make_reader
from recorder_support import ROOT, depth, imu
from test_run_scenarios import SHARED_RUN
from test_viz_scene import feet, footholds, joints

from hexapod.vizlog import export, export_in_place
from services.recorder.core import Sample
from services.recorder.writer import McapFile
from services.viz.plain import plain_json
from shared import mcaplog
from shared.config import RobotConfig, as_dict
from shared.mcaplog import Recording, numbered_path

ROBOT = "hx1"
PERIOD_S = 0.02  # s: control period of the recording below
TICKS_PER_FILE = 60
VIZ_SCHEMAS = {
    "viz/transforms": "foxglove.FrameTransforms",
    "viz/robot": "foxglove.SceneUpdate",
    "viz/plan": "foxglove.SceneUpdate",
    "viz/joints": "foxglove.JointStates",
    "viz/depth": "foxglove.RawImage",
}


def sample(suffix: str, msg: Any, log_time: int) -> Sample:
    encoding = f"application/msgpack;{msg.NAME}"
    return Sample(f"hexapod/{ROBOT}/{suffix}", encoding, msg.encode(), log_time)


def walk(first_tick: int) -> list[Sample]:
    """One file's worth of a walk as the recorder receives it, with a stale live viz message
    (what a run with a live viz recorded) that an export replaces."""
    out = []
    for k in range(first_tick, first_tick + TICKS_PER_FILE):
        t, ns = k * PERIOD_S, 10**9 + k * 20_000_000
        out += [sample("sensors/imu", imu(t), ns), sample("sensors/joints", joints(t), ns + 1)]
        out.append(sample("control/feet", feet(t), ns + 2))
        if k % 10 == 0:
            out += [sample("sensors/depth", depth(t, rows=24, cols=32), ns + 3)]
            out += [sample("control/footholds", footholds(t), ns + 4)]
    live = foxglove.messages.SceneUpdate()
    out.append(Sample(f"hexapod/{ROBOT}/viz/robot", "application/protobuf;foxglove.SceneUpdate",
                      b"live viz" + live.encode(), 10**9))  # fmt: skip
    return out


def recording(tmp_path: Path) -> Path:
    """A set of two files, as a recorder that rotated writes it."""
    first = tmp_path / "run.mcap"
    cfg = {"robot": ROBOT, "config_yaml": yaml.safe_dump(as_dict(RobotConfig()))}
    for index in range(2):
        meta = {mcaplog.META_RUN_CONFIG: cfg, mcaplog.META_RECORDER: {"file_index": str(index)}}
        f = McapFile(numbered_path(first, index), meta)
        for s in walk(index * TICKS_PER_FILE):
            f.write(s)
        f.close()
    return first


def records(path: Path, viz: bool) -> list[tuple[Any, ...]]:
    """Each message of one file (the viz ones, or all the others) as a comparable tuple."""
    return [
        dataclasses.astuple(r)
        for r in mcaplog.LogFile(path).messages()
        if r.suffix.startswith("viz/") == viz
    ]


def check_viz_channels(path: Path) -> Counter[str]:
    """The viz channels of one file have their Foxglove schema stored (so the app decodes them
    without help), protobuf encoding and one transforms/robot/joints per joint state; each of
    our keys but the depth images has its JSON copy, message for message; the message counts
    of every channel."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    counts = summary.statistics.channel_message_counts
    by_suffix: Counter[str] = Counter()
    for ch in summary.channels.values():
        suffix = mcaplog.suffix_of(ch.topic)
        by_suffix[suffix] = counts.get(ch.id, 0)
        if suffix in VIZ_SCHEMAS:
            schema = summary.schemas[ch.schema_id]
            sdk = getattr(foxglove.messages, VIZ_SCHEMAS[suffix].removeprefix("foxglove."))
            assert (ch.message_encoding, schema.name) == ("protobuf", VIZ_SCHEMAS[suffix])
            assert (schema.encoding, schema.data) == ("protobuf", bytes(sdk.get_schema().data))
        if suffix.startswith("viz/json/"):  # schemaless JSON, which Foxglove decodes
            assert (ch.message_encoding, ch.schema_id) == ("json", 0)
    copies = {s.removeprefix("viz/json/"): n for s, n in by_suffix.items() if "viz/json/" in s}
    ours = {s: n for s, n in by_suffix.items() if not s.startswith("viz/")}
    assert copies == {s: n for s, n in ours.items() if s != "sensors/depth"}
    joint_states = by_suffix["sensors/joints"]
    assert joint_states > 0
    for topic in ("viz/transforms", "viz/robot", "viz/joints"):
        assert by_suffix[topic] == joint_states, topic
    assert 0 < by_suffix["viz/depth"] <= by_suffix["sensors/depth"]
    assert by_suffix["viz/plan"] >= by_suffix["control/footholds"]
    return by_suffix


def test_an_export_adds_the_viz_and_keeps_every_recorded_message(tmp_path: Path) -> None:
    log = recording(tmp_path)
    done = export(log, tmp_path / "out.mcap")
    assert [o.name for _, o in done.files] == ["out.mcap", "out.1.mcap"]
    for original, exported in done.files:
        assert records(exported, viz=False) == records(original, viz=False)
        meta, source = mcaplog.LogFile(exported).metadata(), mcaplog.LogFile(original).metadata()
        assert meta.pop(mcaplog.META_EXPORT) == {"source": original.name, "depth_hz": "2"}
        assert meta == source
        assert all(b"live viz" not in r[-1] for r in records(exported, viz=True))
        counts = check_viz_channels(exported)
        # Depth every 0.2 s drawn at most at 2 Hz: at 0 and 0.6 s, then 1.2 and 1.8 s in the
        # second file (the scene runs on across the files of the set).
        assert (counts["sensors/depth"], counts["viz/depth"]) == (6, 2)
    assert sum(done.counts.values()) == sum(len(records(o, viz=True)) for _, o in done.files)


def test_the_json_copy_holds_the_fields() -> None:
    att = dataclasses.replace(imu(1.5), pitch=float("nan"))  # JSON has no NaN: null
    fields = json.loads(plain_json(att))
    assert fields == {"stamp": 1.5, "roll": 0.015, "pitch": None, "yaw": 0.5,
                      "gyro": [0.0, 0.0, 0.0], "accel": [0.0, 0.0, 9.81]}  # fmt: skip


def test_an_array_with_a_non_finite_element_has_null_there_only() -> None:
    att = dataclasses.replace(imu(1.5), gyro=np.array([0.25, np.inf, np.nan]))
    assert json.loads(plain_json(att))["gyro"] == [0.25, None, None]


def test_an_export_is_the_same_bytes_every_time(tmp_path: Path) -> None:
    log = recording(tmp_path)
    a, b = export(log, tmp_path / "a.mcap"), export(log, tmp_path / "b.mcap")
    for (_, x), (_, y) in zip(a.files, b.files, strict=True):
        assert x.read_bytes() == y.read_bytes()


def test_in_place_leaves_the_set_and_its_readers_as_they_were(tmp_path: Path) -> None:
    log = recording(tmp_path)
    before = [records(p, viz=False) for p in mcaplog.set_paths(log)]
    export_in_place(log)
    assert [records(p, viz=False) for p in mcaplog.set_paths(log)] == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.1.mcap", "run.mcap"]
    assert Recording(log).channels().keys() >= {f"hexapod/{ROBOT}/{s}" for s in VIZ_SCHEMAS}


def test_the_command_never_overwrites(tmp_path: Path) -> None:
    log = recording(tmp_path)
    out = tmp_path / "out.mcap"
    out.write_bytes(b"mine")
    argv = [sys.executable, "-m", "hexapod", "export", str(log), str(out)]
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "exists" in proc.stderr
    assert out.read_bytes() == b"mine"


@SHARED_RUN
def test_a_plain_recorded_run_opens_in_foxglove(
    scenario_runs: Callable[[str], dict[str, Any]],
) -> None:
    """`hexapod run flat-straight --record X` (no --viz): X has the viz channels, one robot
    scene per joint state, and its summary was taken from the log as recorded."""
    s = scenario_runs("flat-straight")
    counts = check_viz_channels(s["_record"])
    assert counts["sensors/joints"] == s["ticks"]
    assert "viz" not in s["processes"]
    assert np.isclose(counts["viz/depth"], s["sim_time_s"] * 2, atol=1)  # 2 Hz of sim time
