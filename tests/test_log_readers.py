"""`hexapod report` and `hexapod replay` (and `--verify`) given files that are no recording,
or recordings with a bad chunk: one line naming the file, exit 2, no traceback; a set of
files is read whole and named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from recorder_support import clock

from hexapod.cli import main
from services.recorder.core import Sample
from services.recorder.writer import McapFile
from shared import mcaplog

COMMANDS = [
    ["report"],
    ["replay", "--fast"],
    ["replay", "--verify", "tilt"],
]
NOT_RECORDINGS = {
    "empty": b"",
    "random": bytes(np.random.default_rng(7).integers(0, 256, 2048, dtype=np.uint8)),
    "magic-only": b"\x89MCAP0\r\n",
    "yaml": b"name: flat\nduration_s: 5\n",
}


def clock_log(path: Path, ticks: range, every: int = 50) -> None:
    f = McapFile(path, {mcaplog.META_RECORDER: {"file_index": "0"}})
    for i in ticks:
        f.write(Sample("hexapod/r/clock", "application/msgpack;Clock", clock(i).encode(), i))
        if i % every == every - 1:
            f.flush()
    f.close()


@pytest.mark.parametrize("command", COMMANDS, ids=[" ".join(c) for c in COMMANDS])
@pytest.mark.parametrize("kind", sorted(NOT_RECORDINGS))
def test_a_file_that_is_no_recording_exits_2_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: list[str], kind: str
) -> None:
    path = tmp_path / f"{kind}.mcap"
    path.write_bytes(NOT_RECORDINGS[kind])
    assert (
        main(
            [
                command[0],
                str(path),
                *command[1:],
                *(["--out", str(tmp_path / "r")] if command[0] == "report" else []),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"hexapod {command[0]}: {path}: "), err
    assert not (tmp_path / "r").exists()


def test_report_reads_the_set_and_tells_of_a_corrupt_chunk(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first = tmp_path / "run.mcap"
    clock_log(first, range(300))
    clock_log(mcaplog.numbered_path(first, 1), range(300, 400))
    with open(first, "rb") as fh:
        chunk = make_reader(fh).get_summary().chunk_indexes[2]
    data = bytearray(first.read_bytes())
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[middle : middle + 8] = b"\xff" * 8
    first.write_bytes(bytes(data))
    assert main(["report", str(first), "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == "hexapod report: read 2 files: run.mcap, run.1.mcap"
    assert err[1].startswith(f"hexapod report: {first}: skipped a corrupt chunk before byte")
    summary = (tmp_path / "r" / "summary.json").read_text()
    assert '"corrupt_chunks": 1' in summary and '"ticks": 350' in summary


def read_all(path: Path) -> None:
    """Everything a reader asks of a file; only LogError may come out."""
    log = mcaplog.LogFile(path)
    try:
        list(log.messages())
        log.metadata()
        log.channels()
        log.statistics()
    except mcaplog.LogError as exc:
        assert str(exc).startswith(f"{path}: ") and "\n" not in str(exc)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.binary(max_size=4096))
def test_arbitrary_bytes_read_or_raise_log_error(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "fuzz.mcap"
    path.write_bytes(data)
    read_all(path)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), min_size=1, max_size=8),
       cut=st.floats(0.0, 1.0))  # fmt: skip
@example(flips=[(0.443359375, 1)], cut=1.0)  # a chunk's data length read as 2^56: MemoryError
def test_damaged_recordings_read_or_raise_log_error(
    tmp_path: Path, flips: list[tuple[float, int]], cut: float
) -> None:
    path = tmp_path / "good.mcap"
    if not path.exists():
        clock_log(path, range(120), every=20)
    data = bytearray(path.read_bytes())
    for where, value in flips:
        data[int(where * (len(data) - 1))] = value
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data[: max(1, int(cut * len(data)))]))
    read_all(damaged)
