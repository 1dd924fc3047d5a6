"""`hexapod bench`: benchmarks, reported and never asserted (DEVELOPERS.md).

`hexapod bench height` times the height query (services/height/bench.py).

`hexapod bench bus` is the floor under the chain: one lockstep tick's messages between seven
processes over the stack's Zenoh config, with handlers that do nothing (hexapod/benchbus.py).

`hexapod bench chain` runs the real stack (`hexapod run SCENARIO --record --summary`, a
subprocess) once per control rate (`--set timing.control_rate_hz=R`) and reports, from the
recording alone unless said otherwise:

  cpu                per service with a status (sim, guidance, tilt, planner, height, legs,
                     recorder, viz): `ms_per_tick`, `s_per_sim_s` and `percent_of_core`, the
                     growth of its status `cpu_s` (the process's own CPU time, all threads)
                     between its statuses received while the clock ran, over the sim time
                     between them (each status placed in sim time by the clocks the recorder
                     received around it); `render`, the sim's render worker process, the
                     same way from the sim's status `render_cpu_s` (the worker's CPU time as
                     of its last frame); `total` sums them. Neither the router nor the
                     `hexapod run` launcher is in it.
  process_tree_cpu   CPU s of the whole `hexapod run` process tree (launcher, router, every
                     service, the render worker; start-up and shut-down included), from the
                     bench's rusage of its reaped children, and per sim second.
  latency_ms         sensor-to-joint-command latency over the bus, p50/p99/max: for each tick
                     k, the recorder's reception time of cmd/joints(k) minus its earliest
                     reception of clock(k), sensors/imu, sensors/joints or sensors/lps of tick
                     k (depth is stamped at its capture, three ticks before it is sent). One
                     observer's clock (the recorder's wall clock at its Zenoh callback), so no
                     offset between processes, but each end carries the recorder's own
                     delivery delay.
  real_time_factor   sim time over the sim's wall time from tick 0 to the end (the run's end
                     RunInfo); `missed_ticks` from there too; `control_rate_hz` from the clock.

`--realtime --viz` is the `hexapod up` measurement: the sim paced to the wall clock with the
recorder and the Foxglove viz running.
"""

from __future__ import annotations

import argparse
import itertools
import json
import resource
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hexapod import benchbus
from hexapod.supervisor import ROOT
from shared import messages as m
from shared.mcaplog import Recording, decode_record

BENCHES = {"height": "services.height.bench"}
# Keys whose tick-k sample starts tick k of the chain (depth is stamped at capture: excluded).
TICK_START_KEYS = ("clock", "sensors/imu", "sensors/joints", "sensors/lps")
COMMAND_KEY = "cmd/joints"
RATE_KEY = "timing.control_rate_hz"
DEFAULT_RATES_HZ = (50.0, 100.0)
NS_PER_S = 1e9
RENDER, RENDER_FIELD = "render", "render_cpu_s"  # the sim's render worker, in the sim's status


@dataclass
class ChainLog:
    """What the chain figures need of a recording: reception times (ns, the recorder's
    log_time) by tick, the services' statuses and the run's end."""

    period_s: float = 0.0
    clock_log_ns: list[int] = field(default_factory=list)
    clock_stamps: list[float] = field(default_factory=list)
    tick_start_ns: dict[int, int] = field(default_factory=dict)  # tick -> earliest reception
    command_ns: dict[int, int] = field(default_factory=dict)  # tick -> first cmd/joints
    status: dict[str, list[tuple[int, m.ServiceStatus]]] = field(
        default_factory=lambda: defaultdict(list)
    )
    end: m.RunInfo | None = None


def read_chain_log(rec: Recording) -> ChainLog:
    """One pass over a recording set, decoding only the keys the figures use."""
    log = ChainLog()
    wanted = {*TICK_START_KEYS, COMMAND_KEY, "run"}
    samples: list[tuple[int, float]] = []  # (log_time, stamp) of the sensor samples
    for r in rec.messages():
        suffix = r.suffix
        if suffix not in wanted and not suffix.startswith("status/"):
            continue
        msg = decode_record(r)
        if isinstance(msg, m.Clock):
            log.period_s = msg.period_s
            log.clock_log_ns.append(r.log_time)
            log.clock_stamps.append(msg.stamp)
            _earliest(log.tick_start_ns, msg.tick, r.log_time)
        elif isinstance(msg, m.JointCommand):
            log.command_ns.setdefault(msg.tick, r.log_time)
        elif isinstance(msg, m.ServiceStatus):
            log.status[msg.service].append((r.log_time, msg))
        elif isinstance(msg, m.RunInfo) and msg.event == "end":
            log.end = msg
        elif msg is not None and suffix in TICK_START_KEYS:
            samples.append((r.log_time, msg.stamp))
    for log_ns, stamp in samples if log.period_s else ():
        _earliest(log.tick_start_ns, round(stamp / log.period_s), log_ns)
    return log


def _earliest(by_tick: dict[int, int], tick: int, log_ns: int) -> None:
    by_tick[tick] = min(log_ns, by_tick.get(tick, log_ns))


def latency_ms(log: ChainLog) -> dict[str, float | int] | None:
    """Sensor-to-joint-command latency (ms) per tick: p50, p99, max and the tick count."""
    ticks = sorted(log.command_ns.keys() & log.tick_start_ns.keys())
    if not ticks:
        return None
    ms = np.array([log.command_ns[k] - log.tick_start_ns[k] for k in ticks]) / 1e6
    return {
        "p50": round(float(np.percentile(ms, 50)), 3),
        "p99": round(float(np.percentile(ms, 99)), 3),
        "max": round(float(ms.max()), 3),
        "ticks": len(ticks),
    }


def service_cpu(log: ChainLog) -> dict[str, dict[str, float]]:
    """Per service (and `total`): CPU ms per tick, CPU s per sim s and % of one core, over
    consecutive statuses of one process (a restart starts a new pair) received while the clock
    ran; a service with fewer than two such statuses is left out. `render`: the sim's render
    worker, from the sim's `render_cpu_s`."""
    if len(log.clock_log_ns) < 2:
        return {}
    out: dict[str, dict[str, float]] = {}
    for service, statuses in sorted(log.status.items()):
        for name, key in ((service, "cpu_s"), (RENDER, RENDER_FIELD)):  # render: the sim's
            figures = _cpu_rate(log, statuses, key)
            if figures is not None:
                out[name] = figures
    if out:
        # Each service's own window: the total is the sum of the per-service rates.
        out["total"] = {
            k: round(sum(v[k] for v in out.values()), 3)
            for k in ("ms_per_tick", "s_per_sim_s", "percent_of_core")
        }
    return out


def _cpu_rate(
    log: ChainLog, statuses: list[tuple[int, m.ServiceStatus]], key: str
) -> dict[str, float] | None:
    """The growth of the CPU seconds in `key` between consecutive statuses of one process
    received while the clock ran, per tick, per sim s and per wall s (None: no such pair)."""
    first, last = log.clock_log_ns[0], log.clock_log_ns[-1]
    inside = [(t, s) for t, s in statuses if first <= t <= last]
    cpu = sim = wall = 0.0
    for (t0, a), (t1, b) in itertools.pairwise(inside):
        if a.pid == b.pid and _has_cpu(a, key) and _has_cpu(b, key):
            cpu += float(b.details[key]) - float(a.details[key])
            sim += float(np.diff(np.interp([t0, t1], log.clock_log_ns, log.clock_stamps))[0])
            wall += (t1 - t0) / NS_PER_S
    return _cpu_figures(cpu, sim, wall, log.period_s) if sim > 0 else None


def _has_cpu(status: m.ServiceStatus, key: str) -> bool:
    value = status.details.get(key)
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _cpu_figures(cpu_s: float, sim_s: float, wall_s: float, period_s: float) -> dict[str, float]:
    return {
        "ms_per_tick": round(1e3 * cpu_s / sim_s * period_s, 3),
        "s_per_sim_s": round(cpu_s / sim_s, 3),
        "percent_of_core": round(100.0 * cpu_s / wall_s, 1) if wall_s > 0 else 0.0,
    }


def chain_figures(rec: Recording) -> dict[str, Any]:
    """The chain benchmark's figures of one recorded run (module docstring)."""
    log = read_chain_log(rec)
    end = log.end
    sim_s = float(end.details.get("sim_time", 0.0)) if end else 0.0
    wall_s = float(end.details.get("wall_time_s", 0.0)) if end else 0.0
    return {
        "control_rate_hz": round(1.0 / log.period_s, 3) if log.period_s else None,
        "sim_time_s": round(sim_s, 3),
        "wall_time_s": round(wall_s, 3),
        "real_time_factor": round(sim_s / wall_s, 4) if wall_s > 0 else None,
        "ticks": end.ticks if end else len(log.clock_stamps),
        "missed_ticks": end.missed_ticks if end else None,
        "latency_ms": latency_ms(log),
        "cpu": service_cpu(log),
    }


@dataclass(frozen=True)
class ChainRun:
    """One `hexapod run` of the chain benchmark."""

    scenario: str
    rate_hz: float
    duration_s: float | None
    realtime: bool
    viz: bool

    def argv(self, record: Path, summary: Path) -> list[str]:
        out = [sys.executable, "-m", "hexapod", "run", self.scenario, "--record", str(record)]
        out += ["--raw"]  # the chain alone: no export after the run in the process-tree CPU
        out += ["--summary", str(summary), "--set", f"{RATE_KEY}={self.rate_hz:g}"]
        out += ["--duration", f"{self.duration_s:g}"] if self.duration_s is not None else []
        return out + ["--realtime"] * self.realtime + ["--viz"] * self.viz


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def bench_one(run: ChainRun, workdir: Path, quiet: bool) -> dict[str, Any]:
    """Run the stack once and compute its figures; the run's own stderr (progress) goes to
    ours unless `quiet`, then to `run.log` in `workdir`."""
    workdir.mkdir(parents=True, exist_ok=True)
    record, summary_path = workdir / "run.mcap", workdir / "summary.json"
    cpu0, wall0 = _children_cpu_s(), time.monotonic()
    with open(workdir / "run.log", "wb") as err:
        code = subprocess.call(
            run.argv(record, summary_path),
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=err if quiet else None,
        )
    tree_cpu_s, wall_s = _children_cpu_s() - cpu0, time.monotonic() - wall0
    out: dict[str, Any] = {"scenario": run.scenario, "exit_code": code, "record": str(record)}
    if not summary_path.exists():
        return {**out, "error": f"no summary; see {workdir / 'run.log'}"}
    summary = json.loads(summary_path.read_text())
    figures = chain_figures(Recording(record))
    sim_s = figures["sim_time_s"]
    return {
        **out,
        **figures,
        "restarts": {k: p["restarts"] for k, p in summary["processes"].items() if p["restarts"]},
        "process_tree_cpu": {
            "cpu_s": round(tree_cpu_s, 3),
            "s_per_sim_s": round(tree_cpu_s / sim_s, 3) if sim_s else None,
            "launch_wall_s": round(wall_s, 3),
        },
    }


def cmd_chain(args: argparse.Namespace) -> int:
    workdir = Path(tempfile.mkdtemp(prefix="hexapod-bench-chain-"))
    results = {}
    for rate in args.rates:
        run = ChainRun(args.scenario, rate, args.duration, args.realtime, args.viz)
        print(f"bench chain: {args.scenario} at {rate:g} Hz ({workdir})", file=sys.stderr)
        results[f"{rate:g}"] = bench_one(run, workdir / f"{rate:g}hz", quiet=args.json)
    doc = {
        "scenario": args.scenario,
        "realtime": args.realtime,
        "viz": args.viz,
        "rates": results,
    }
    print(json.dumps(doc, indent=2) if args.json else chain_table(doc))
    return 0 if all(r.get("exit_code") == 0 for r in results.values()) else 1


# The table's rows: label and the path to the figure in each rate's result.
TABLE_ROWS = (
    ("control rate (Hz)", ("control_rate_hz",)),
    ("sim time (s)", ("sim_time_s",)),
    ("real-time factor", ("real_time_factor",)),
    ("missed ticks", ("missed_ticks",)),
    ("latency p50 (ms)", ("latency_ms", "p50")),
    ("latency p99 (ms)", ("latency_ms", "p99")),
    ("latency max (ms)", ("latency_ms", "max")),
    ("cpu s/sim s, services", ("cpu", "total", "s_per_sim_s")),
    ("cpu s/sim s, process tree", ("process_tree_cpu", "s_per_sim_s")),
    ("exit code", ("exit_code",)),
)


def _at(result: Any, path: tuple[str, ...]) -> Any:
    for key in path:
        result = result.get(key) if isinstance(result, dict) else None
    return result


def chain_table(doc: dict[str, Any]) -> str:
    """The readable form of a chain benchmark: one column per control rate."""
    results = list(doc["rates"].values())
    services = sorted({s for r in results for s in r.get("cpu", {})} - {"total"})
    cpu_rows = [(f"cpu ms/tick {s}", ("cpu", s, "ms_per_tick")) for s in [*services, "total"]]
    rows = [*TABLE_ROWS[:7], *cpu_rows, *TABLE_ROWS[7:]]
    mode = ("paced, " if doc["realtime"] else "lockstep, ") + ("viz" if doc["viz"] else "no viz")
    lines = [f"hexapod bench chain: {doc['scenario']} ({mode})"]
    for label, path in rows:
        lines.append(f"  {label:<28}" + "".join(f"{_cell(_at(r, path)):>12}" for r in results))
    return "\n".join(lines)


def _cell(value: Any) -> str:
    return "-" if value is None else f"{value:g}" if isinstance(value, float) else str(value)


def cmd_external(args: argparse.Namespace) -> int:
    argv = [sys.executable, "-m", BENCHES[args.name], *(["--json"] if args.json else [])]
    return subprocess.call(argv, cwd=ROOT)


def cmd_bus(args: argparse.Namespace) -> int:
    argv = [sys.executable, "-m", "hexapod.benchbus", "--ticks", str(args.ticks)]
    argv += ["--ticks-per-s", str(args.ticks_per_s), *(["--json"] if args.json else [])]
    return subprocess.call(argv, cwd=ROOT)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="run a benchmark",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    benches = p.add_subparsers(dest="name", metavar="NAME", required=True)
    for name in BENCHES:
        b = benches.add_parser(name, help=f"the {name} benchmark ({BENCHES[name]})")
        b.add_argument("--json", action="store_true", help="machine-readable output")
        b.set_defaults(func=cmd_external)
    bus = benches.add_parser(
        "bus",
        help="the bus alone: one lockstep tick's messages, null handlers",
        description=benchbus.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    benchbus.add_args(bus)
    bus.set_defaults(func=cmd_bus)
    c = benches.add_parser("chain", help="the control chain over the bus, per control rate")
    c.add_argument("--scenario", default="flat-straight", help="scenario (default flat-straight)")
    c.add_argument("--duration", type=float, help="sim seconds (default: the scenario's)")
    c.add_argument(
        "--rates",
        type=float,
        nargs="+",
        default=list(DEFAULT_RATES_HZ),
        metavar="HZ",
        help="control rates (default 50 100)",
    )
    c.add_argument("--realtime", action="store_true", help="pace the sim to the wall clock")
    c.add_argument("--viz", action="store_true", help="also run the Foxglove viz service")
    c.add_argument("--json", action="store_true", help="print one JSON document")
    c.set_defaults(func=cmd_chain)
