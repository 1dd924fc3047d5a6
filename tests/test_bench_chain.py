"""`hexapod bench chain`'s figures from a recording: a synthetic log with known reception
times, CPU counters and a restart mid-run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from recorder_support import clock, imu

from hexapod.bench import chain_figures, chain_table
from services.recorder.core import Sample
from services.recorder.writer import McapFile
from shared import mcaplog
from shared import messages as m

PERIOD_S = 0.01  # s, a 100 Hz chain
TICKS = 200
WALL0_NS = 1_700_000_000 * 10**9  # ns, the recorder's wall clock at tick 0
TICK_WALL_NS = 20_000_000  # ns of wall time per tick: real-time factor 0.5
LATE_NS = {57: 12_000_000, 58: 8_000_000, 120: 6_000_000}  # ns, slow commands; others 3 ms


def _put(f: McapFile, suffix: str, msg: m.Message, log_ns: int) -> None:
    f.write(Sample(f"hexapod/r/{suffix}", f"application/msgpack;{msg.NAME}", msg.encode(), log_ns))


def _status(
    service: str, pid: int, cpu_s: float, wall_s: float, **details: float
) -> m.ServiceStatus:
    return m.ServiceStatus(
        stamp=wall_s,
        service=service,
        pid=pid,
        state="running",
        bus_time=0.0,
        counters={},
        details={"cpu_s": cpu_s, "up_s": 1.0, **details},
    )


def write_log(path: Path) -> None:
    """Tick k: imu at +0.5 ms (received before the clock), clock at +1 ms, cmd/joints at
    +3 ms (later at the LATE_NS ticks). legs: a status every 50 ticks, 2 ms of CPU a tick, restarted
    (new pid, counter from 0) after tick 100; sim: 3 ms a tick, its render worker 1 ms, a status
    every 50 ticks; planner: one status only."""
    f = McapFile(path, {mcaplog.META_RECORDER: {"file_index": "0"}})
    for k in range(TICKS + 1):
        t = WALL0_NS + k * TICK_WALL_NS
        _put(f, "sensors/imu", imu(k * PERIOD_S), t + 500_000)
        _put(f, "clock", clock(k, PERIOD_S), t + 1_000_000)
        late = LATE_NS.get(k, 3_000_000)
        _put(
            f,
            "cmd/joints",
            m.JointCommand(stamp=k * PERIOD_S, tick=k, position=np.zeros(18)),
            t + late,
        )
        if k % 50 == 0:
            pid, since = (1, 0) if k <= 100 else (2, 100)
            _put(
                f, "status/legs", _status("legs", pid, 0.002 * (k - since), t / 1e9), t + 2_000_000
            )
            sim = _status("sim", 4, 0.003 * k, t / 1e9, render_cpu_s=0.001 * k)
            _put(f, "status/sim", sim, t + 2_000_000)
        if k == 10:
            _put(f, "status/planner", _status("planner", 3, 1.0, t / 1e9), t + 2_000_000)
    end = m.RunInfo(
        stamp=TICKS * PERIOD_S,
        scenario="flat",
        event="end",
        ticks=TICKS,
        missed_ticks=1,
        details={"sim_time": TICKS * PERIOD_S, "wall_time_s": TICKS * TICK_WALL_NS / 1e9},
    )
    _put(f, "run", end, WALL0_NS + TICKS * TICK_WALL_NS + 5_000_000)
    f.close()


@pytest.fixture
def figures(tmp_path: Path) -> dict:
    write_log(tmp_path / "run.mcap")
    return chain_figures(mcaplog.Recording(tmp_path / "run.mcap"))


def test_the_run_figures_come_from_the_end_and_the_clock(figures: dict) -> None:
    assert figures["control_rate_hz"] == 100.0
    assert figures["real_time_factor"] == 0.5
    assert (figures["ticks"], figures["missed_ticks"]) == (TICKS, 1)


def test_latency_runs_from_the_first_sample_of_a_tick_to_its_command(figures: dict) -> None:
    lat = figures["latency_ms"]
    assert lat["ticks"] == TICKS + 1
    assert lat["p50"] == 2.5  # from the imu, not the clock (2 ms)
    assert lat["max"] == 11.5
    assert lat["p99"] == 5.5  # the third slowest of 201 ticks


def test_cpu_per_tick_skips_a_restart_and_a_lone_status(figures: dict) -> None:
    cpu = figures["cpu"]
    assert set(cpu) == {"legs", "sim", "render", "total"}  # planner: one status spans no time
    # 2 ms of CPU per tick, 0.2 s per sim s, 10 % of a core at 20 ms of wall time per tick;
    # the pair across the restart (cpu_s going back) is left out.
    assert cpu["legs"] == {"ms_per_tick": 2.0, "s_per_sim_s": 0.2, "percent_of_core": 10.0}
    assert cpu["sim"] == {"ms_per_tick": 3.0, "s_per_sim_s": 0.3, "percent_of_core": 15.0}
    assert cpu["render"] == {"ms_per_tick": 1.0, "s_per_sim_s": 0.1, "percent_of_core": 5.0}
    assert cpu["total"] == {"ms_per_tick": 6.0, "s_per_sim_s": 0.6, "percent_of_core": 30.0}


def test_the_table_has_a_column_per_rate(figures: dict) -> None:
    doc = {"scenario": "flat", "realtime": False, "viz": False, "rates": {"100": figures}}
    text = chain_table(doc)
    assert "cpu ms/tick legs" in text and "cpu ms/tick render" in text
    assert "latency p99 (ms)" in text
    assert text.splitlines()[1].split()[-1] == "100"
