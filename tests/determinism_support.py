"""Lockstep runs that load cannot change: busy loops on every core, a frozen service, and the
comparison of two runs' summaries to the bit, minus what the wall clock decides.

`make determinism` runs flat-straight and rubble on the machine as it is, then again under two
busy loops, and prints every difference (exit 1 on one, or on a missed tick)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

# Summary fields that measure the machine, not the run.
WALL_CLOCK = frozenset(
    {"cpu_percent", "height_query_ms", "processes", "real_time_factor", "record",
     "run_wall_time_s", "wall_time_s"}
)  # fmt: skip


def comparable(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary without its wall-clock fields, the recording's file names (and the test's
    own `_` keys)."""
    out = {k: v for k, v in summary.items() if k not in WALL_CLOCK and not k.startswith("_")}
    if "recording" in out:
        out["recording"] = {k: v for k, v in out["recording"].items() if k != "files"}
    return out


def differences(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """One line per comparable field that differs between two summaries."""
    a, b = comparable(a), comparable(b)
    return [f"{k}: {a.get(k)!r} != {b.get(k)!r}" for k in sorted(a.keys() | b.keys())
            if a.get(k) != b.get(k)]  # fmt: skip


@contextmanager
def busy_loops(n: int = 2) -> Iterator[None]:
    """`n` processes spinning on the CPU for the duration of the block."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def freeze(pid: int, seconds: float) -> None:
    """SIGSTOP a process for `seconds`: a service starved of CPU, still alive on the bus."""
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        os.kill(pid, signal.SIGCONT)


def main(scenarios: list[str]) -> int:
    from test_run_scenarios import run_scenario

    failed = False
    for name in scenarios:
        runs = {}
        for label in ("as is", "two busy loops"):
            work = Path(tempfile.mkdtemp(prefix=f"determinism-{name}-"))
            t0 = time.monotonic()
            if label == "as is":
                runs[label] = run_scenario(work, name)
            else:
                with busy_loops():
                    runs[label] = run_scenario(work, name)
            wall, load = time.monotonic() - t0, os.getloadavg()[0]
            s = runs[label]
            print(f"{name} {label}: missed_ticks {s['missed_ticks']}, {wall:.0f} s wall "
                  f"(load {load:.1f}), rtf {s['real_time_factor']}")  # fmt: skip
            failed |= s["missed_ticks"] != 0
        diff = differences(*runs.values())
        print(f"{name}: {len(comparable(runs['as is']))} fields compared, {len(diff)} differ")
        print("\n".join(f"  {d}" for d in diff) or json.dumps(comparable(runs["as is"]))[:400])
        failed |= bool(diff)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:] or ["flat-straight", "rubble"]))
