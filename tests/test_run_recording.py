"""`hexapod run` and its recording: an existing recording is kept, a killed recorder costs a
gap and not the recording, and the run then says it does not count (exit 1)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT
from recorder_kills import run_killing_recorder

from hexapod.cli import main
from hexapod.recording import counter, recording_summary, sim_gaps
from services.recorder.core import Sample
from services.recorder.writer import LogSet
from shared import messages as m
from shared.mcaplog import Recording, set_paths


def test_an_existing_recording_is_kept_unless_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    record = tmp_path / "run.mcap"
    for path in (record, tmp_path / "run.1.mcap"):
        path.write_bytes(b"an earlier run")
    assert main(["run", "flat-straight", "--record", str(record), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"hexapod run: {record} and 1 more file(s) of its set exists; "
        "pass --overwrite to replace it"
    ]
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nduration_s: -1\n")
    assert main(["run", str(bad), "--record", str(record), "--overwrite", "--quiet"]) == 2
    assert [p.read_bytes() for p in set_paths(record)] == [b"an earlier run"] * 2


GAPS = [  # (clock stamps, period, gaps)
    ([0.0, 0.02, 0.04], 0.02, []),
    ([0.0, 0.02, 0.5, 0.52], 0.02, [0.46]),
    ([0.0, 0.02, 0.045], 0.02, []),  # within 1.5 periods: jitter, not a hole
    ([0.0, 1.0, 1.01, 3.0], 0.01, [0.99, 1.98]),
]


@pytest.mark.parametrize(("stamps", "period", "gaps"), GAPS)
def test_sim_gaps(stamps: list[float], period: float, gaps: list[float]) -> None:
    assert sim_gaps(stamps, period) == gaps


@pytest.mark.parametrize(
    ("text", "value"),
    [("12", 12), ("0", 0), ("-3", 0), ("1e9", 0), ("", 0), (None, 0), ("9" * 17, 0), ("٣", 0)],
)
def test_counters_of_untrusted_metadata(text: object, value: int) -> None:
    assert counter(text) == value


def test_recording_summary_of_an_empty_set(tmp_path: Path) -> None:
    from test_log_readers import clock_log

    clock_log(tmp_path / "a.mcap", range(0))
    out = recording_summary(Recording(tmp_path / "a.mcap"), [], [], 2.0)
    assert out["recording"]["missing_s"] == 2.0 and not out["recording"]["complete"]
    run = m.RunInfo(stamp=0.0, scenario="s", event="start", ticks=0, missed_ticks=0,
                    details={"duration_s": float("nan")})  # fmt: skip
    out = recording_summary(Recording(tmp_path / "a.mcap"), [], [run], None)
    assert out["recording"]["missing_s"] == 0.0 and out["dropped_messages"] == 0


@pytest.mark.integration
def test_a_killed_recorder_costs_a_gap_not_the_recording(tmp_path: Path) -> None:
    """Defect 2: a recorder restarted with the same --out erased what it had recorded, and
    the run exited 0 with a summary of the tail."""
    run = run_killing_recorder(tmp_path, "flat-straight", 5.0, [2.0])
    assert run.returncode == 1, run.stderr[-3000:]
    assert (
        "hexapod run: the recorder died 1 time(s), last with signal SIGKILL; "
        "the recording is 2 file(s); see "
    ) in run.stderr
    assert "hexapod run: the recording is incomplete: it misses" in run.stderr
    s = run.summary
    rec = s["recording"]
    assert rec["files"] == [str(tmp_path / "run.mcap"), str(tmp_path / "run.1.mcap")]
    # The sim holds while the recorder restarts: the kill costs only what it had not flushed.
    assert rec["missing_s"] == pytest.approx(sum(rec["gaps_s"]), abs=1e-3)
    assert rec["missing_s"] <= 1.0
    assert not rec["complete"] and rec["recorder_sessions"] == 2
    assert s["processes"]["recorder"]["restarts"] == 1
    assert s["sim_time_s"] == 5.0 and s["ticks"] == 251 - round(rec["missing_s"] * 50)
    first = [msg.stamp for _, msg in Recording(rec["files"][0]).files[0].decoded({"clock"})]
    assert first[0] == 0.0 and first[-1] <= run.kills[0][0]  # the run's start is kept
    json.dumps(run.figures())


@pytest.mark.integration
def test_a_write_error_fails_the_run(tmp_path: Path) -> None:
    """Defect 6: on a full disk the recorder hung without recording and the run exited 0.
    Here every file of the run may grow to 300 kB (EFBIG, as ENOSPC; a file, not the disk,
    is full): only the recording reaches that."""
    from test_recorder_bus import limit_file_size

    record, summary = tmp_path / "run.mcap", tmp_path / "summary.json"
    done = subprocess.run(
        [sys.executable, "-m", "hexapod", "run", "flat-straight", "--duration", "8", "--quiet",
         "--record", str(record), "--summary", str(summary)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        preexec_fn=limit_file_size(300_000),
    )  # fmt: skip
    assert done.returncode == 1, done.stderr[-3000:]
    assert "hexapod run: the recorder died" in done.stderr and "exit code 1" in done.stderr
    assert "hexapod run: the recording is incomplete" in done.stderr
    rec = json.loads(summary.read_text())["recording"]
    assert rec["files"][0] == str(record) and rec["missing_s"] > 0  # a restart writes run.1
    logs = Path(done.stderr.split("services and logs in ")[1].split()[0]) / "logs"
    assert "File too large" in (logs / "recorder.log").read_text()


def test_dropped_messages_sum_the_last_counters_of_each_session(tmp_path: Path) -> None:
    first = tmp_path / "run.mcap"
    counts = {"dropped": 0, "bad_stamps": 0}
    for session, (dropped, rotations) in enumerate([(3, 2), (4, 0)]):
        meta = {"recorder": {"session": str(session)}}
        log = LogSet(first, lambda _i, m=meta: m, flush_s=0.0, counters=lambda: dict(counts),
                     max_bytes=1 if rotations else None)  # fmt: skip
        for tick in range(3):
            counts["dropped"] += dropped if tick == 2 else 0
            log.write(Sample("hexapod/r/clock", "application/msgpack;Clock", b"\x80", tick))
            log.tick()
        log.close()
        counts["dropped"] = 0  # a restarted recorder counts from 0
    rec = Recording(first)
    assert len(rec.files) == 5  # session 0 rotated into 4 files
    out = recording_summary(rec, [], [], None)
    assert out["dropped_messages"] == 7 and out["recording"]["recorder_sessions"] == 2
