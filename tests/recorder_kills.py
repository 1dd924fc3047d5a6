"""Kill the recorder of a `hexapod run` at chosen sim times and measure what the recording set
lost per kill: `python tests/recorder_kills.py [SCENARIO DURATION_S KILL_AT_S...]` prints the
figures (the acceptance run of issue 9: flat-straight, 30 s, 3 kills); the gate runs a short
one (tests/test_run_recording.py)."""

from __future__ import annotations

import itertools
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from shared import keys  # noqa: E402 (after the path, when run as a script)
from shared.mcaplog import Recording  # noqa: E402
from shared.messages import Clock, DecodeError, decode  # noqa: E402

if TYPE_CHECKING:
    import zenoh

PID_LINE = re.compile(r"(?:started|restarted) recorder \(pid (\d+)")


@dataclass
class KilledRun:
    returncode: int
    stderr: str
    summary: dict[str, Any]
    kills: list[tuple[float, float]] = field(default_factory=list)  # (sim s, wall s) at kill
    wall_gaps_s: list[float] = field(default_factory=list)  # log-time holes of the clock

    def figures(self) -> dict[str, Any]:
        rec = self.summary["recording"]
        return {
            "returncode": self.returncode,
            "kills_at_sim_s": [round(k[0], 2) for k in self.kills],
            "files": len(rec["files"]),
            "gaps_sim_s": rec["gaps_s"],
            "gaps_wall_s": self.wall_gaps_s,
            "missing_s": rec["missing_s"],
            "complete": rec["complete"],
            "recorder_restarts": self.summary["processes"]["recorder"]["restarts"],
            "sim_time_s": self.summary["sim_time_s"],
            "run_wall_time_s": self.summary["run_wall_time_s"],
        }


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wall_gaps(record: Path, period_s: float) -> list[float]:
    """Wall time (log time, s) between the clock ticks on either side of each sim-time hole."""
    clocks = [(msg.stamp, rec.log_time) for rec, msg in Recording(record).decoded({"clock"})]
    return [
        round((b[1] - a[1]) / 1e9, 3)
        for a, b in itertools.pairwise(clocks)
        if b[0] - a[0] > 1.5 * period_s
    ]


def open_session(port: str) -> zenoh.Session:
    """A zenoh session on the hub at `port` (the environment is left as it is: a test process
    goes on to other tests, xdist in any order)."""
    import zenoh

    from shared.runtime import BusOptions, zenoh_config

    return zenoh.open(zenoh_config("peer", BusOptions(hub_port=int(port))))


def run_killing_recorder(
    workdir: Path, scenario: str, duration_s: float, kill_at_s: list[float]
) -> KilledRun:
    """`hexapod run` with SIGKILL to its recorder at each sim time of `kill_at_s`."""
    port, robot = str(_free_port()), f"k{uuid.uuid4().hex[:8]}"
    env = dict(os.environ, HEXAPOD_ZENOH_PORT=port, HEXAPOD_ROBOT=robot, PYTHONUNBUFFERED="1")
    record, summary = workdir / "run.mcap", workdir / "summary.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hexapod", "run", scenario, "--duration", str(duration_s),
         "--quiet", "--record", str(record), "--summary", str(summary)],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    pids: list[int] = []
    lines: list[str] = []

    def read_stderr() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line)
            if m := PID_LINE.search(line):
                pids.append(int(m.group(1)))

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    pending = sorted(kill_at_s)
    kills: list[tuple[float, float]] = []
    wall0 = time.monotonic()
    lock = threading.Lock()

    def on_clock(sample: zenoh.Sample) -> None:
        try:
            stamp = decode(Clock, sample.payload.to_bytes()).stamp
        except DecodeError:
            return
        with lock:
            if pending and stamp >= pending[0] and pids:
                pending.pop(0)
                os.kill(pids[-1], signal.SIGKILL)
                kills.append((stamp, time.monotonic() - wall0))

    session = open_session(port)
    session.declare_subscriber(keys.key("clock", robot), on_clock)
    try:
        proc.wait(600)
    finally:
        session.close()
        reader.join(10)
    out = json.loads(summary.read_text()) if summary.exists() else {}
    period = 1.0 / out["control_rate_hz"] if out else 0.02
    gaps = wall_gaps(record, period) if record.exists() else []
    return KilledRun(proc.returncode, "".join(lines), out, kills, gaps)


if __name__ == "__main__":
    import tempfile

    args = sys.argv[1:] or ["flat-straight", "30", "6", "14", "22"]
    with tempfile.TemporaryDirectory() as d:
        run = run_killing_recorder(Path(d), args[0], float(args[1]), [float(a) for a in args[2:]])
        print(json.dumps(run.figures(), indent=2))
        print(run.stderr[-2000:], file=sys.stderr)
        for cmd in (["report", "--out", f"{d}/report"], ["replay", "--fast"]):
            done = subprocess.run(
                [sys.executable, "-m", "hexapod", cmd[0], f"{d}/run.mcap", *cmd[1:]],
                cwd=ROOT, capture_output=True, text=True, timeout=600,
            )  # fmt: skip
            print(f"hexapod {' '.join(cmd)}: exit {done.returncode}", done.stderr.strip()[-600:])
