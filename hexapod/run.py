"""`hexapod run SCENARIO`: a headless lockstep run of a scenario, every service its own process
on a private bus, recorded to MCAP; the summary is computed from the recording alone.

The run fails (exit 1, one line per reason, the summary still written) when the recorder
restarted or failed, the recording misses more than one tick of the duration, or messages
were dropped. An existing `--record` set is kept unless `--overwrite` (exit 2). The `--record`
set of a run that counts gets its Foxglove channels afterwards (`hexapod export`, in place;
`--raw` keeps it as recorded): the viz stays out of the run, whose ticks it would slow."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from hexapod import metrics
from hexapod.launch import (
    ServiceOptions,
    add_config_args,
    add_services,
    check_launch_inputs,
    choose_services,
    common_args,
    free_port,
    peer_config,
    private_env,
    write_config,
)
from hexapod.supervisor import Child, ChildState, Supervisor, exit_text
from hexapod.vizlog import export_in_place
from shared import keys
from shared.mcaplog import LogError, set_paths
from shared.messages import Clock, DecodeError, decode

START_TIMEOUT_S = 90.0
RUN_FAILS = (ChildState.FAILED, ChildState.GAVE_UP)  # a child in one of them ends the run


class Progress:
    """Sim time and real-time factor from the bus clock, drawn on stderr."""

    def __init__(self, duration_s: float, enabled: bool) -> None:
        self.duration_s = duration_s
        self.enabled = enabled
        self.sim_time = 0.0
        self.t0: float | None = None
        self._last_draw = 0.0

    def on_clock(self, sample: zenoh.Sample) -> None:
        try:
            clock = decode(Clock, sample.payload.to_bytes())
        except DecodeError:
            return
        if self.t0 is None:
            self.t0 = time.monotonic()
        self.sim_time = clock.stamp

    def draw(self, final: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (now - self._last_draw < 0.25 and not final):
            return
        self._last_draw = now
        wall = now - self.t0 if self.t0 else 0.0
        rtf = self.sim_time / wall if wall > 0 else 0.0
        frac = min(1.0, self.sim_time / self.duration_s) if self.duration_s else 0.0
        bar = "#" * int(30 * frac)
        state = "waiting for services" if self.t0 is None else f"rtf {rtf:4.1f}x"
        sys.stderr.write(
            f"\r[{bar:<30}] {self.sim_time:6.1f}/{self.duration_s:.0f} s sim  {state}   "
        )
        if final:
            sys.stderr.write("\n")
        sys.stderr.flush()


def build_supervisor(
    args: argparse.Namespace,
    duration: float,
    record: str,
    common: list[str],
    env: dict[str, str],
    log_dir: Path,
) -> Supervisor:
    names = choose_services(None, args.without, hardware=False)
    if not args.viz and "viz" in names:
        names.remove("viz")
    sup = Supervisor(env=env, log_dir=log_dir, fork_server=True)
    sup.add("router")
    options = ServiceOptions(args.scenario, record, duration, args.realtime, gui=False)
    add_services(sup, names, common, options, restart_sim=False)
    return sup


def cmd_run(args: argparse.Namespace) -> int:
    inputs = check_launch_inputs(args.config, args.set, args.scenario)  # errors: exit 2
    scenario, cfg, robot = inputs.scenario, inputs.cfg, inputs.robot
    if args.record and not clear_record(args.record, args.overwrite):
        return 2
    duration = args.duration if args.duration is not None else scenario.duration_s
    workdir = Path(tempfile.mkdtemp(prefix=f"hexapod-run-{scenario.name}-"))
    record = args.record or str(workdir / "run.mcap")
    common = common_args(write_config(workdir, cfg), robot)
    port = int(os.environ.get("HEXAPOD_ZENOH_PORT") or free_port())
    env = private_env(os.environ, port)
    sup = build_supervisor(args, duration, record, common, env, workdir / "logs")
    progress = Progress(duration, enabled=not args.quiet)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    session = zenoh.open(peer_config(port))
    clock_sub: zenoh.Subscriber | None = session.declare_subscriber(
        keys.key("clock", robot), progress.on_clock
    )
    print(
        f"hexapod run {scenario.name}: {duration:g} s sim, services and logs in {workdir}",
        file=sys.stderr,
    )
    wall0 = time.monotonic()
    sim = sup.child("sim")
    sup.start_all()
    completed = False
    code = 1  # of a run that did not complete
    try:
        while not stop.is_set():
            sup.poll()
            progress.draw()
            if clock_sub is not None and progress.t0 is not None and not progress.enabled:
                clock_sub.undeclare()  # only the start was wanted: the ticks cost CPU here
                clock_sub = None
            if sim.state is ChildState.FINISHED:
                completed = True
                break
            if failed := [c for c in sup.children if c.state in RUN_FAILS]:
                c = failed[0]
                log = sup.log_path(c)
                print(f"\nhexapod run: {c.name} failed ({c.how()}); log {log}", file=sys.stderr)
                code = 2 if c.state is ChildState.GAVE_UP else 1
                break
            if progress.t0 is None and time.monotonic() - wall0 > START_TIMEOUT_S:
                print("\nhexapod run: the services did not start in time", file=sys.stderr)
                break
            time.sleep(0.05)
    finally:
        progress.draw(final=True)
        sup.stop_all()
        session.close()
    wall = time.monotonic() - wall0
    if not completed:
        for c in sup.children:
            print(
                f"  {c.name}: {c.state.value}, log {workdir / 'logs' / (c.name + '.log')}",
                file=sys.stderr,
            )
        return code
    try:
        summary = metrics.summarize(record, cfg, duration)
    except LogError as exc:
        print(f"hexapod run: the recording is unreadable: {exc}", file=sys.stderr)
        return 1
    summary["processes"] = sup.processes()
    summary["run_wall_time_s"] = round(wall, 3)
    summary["record"] = record
    write_summary(summary, args.summary, args.json)
    for note in summary["recording"]["problems"]:
        print(f"hexapod run: {note}", file=sys.stderr)
    recorder = next((c for c in sup.children if c.name == "recorder"), None)
    failures = run_failures(summary, recorder, workdir / "logs")
    for why in failures:
        print(f"hexapod run: {why}", file=sys.stderr)
    if args.record and not failures and not args.raw:
        done = export_in_place(record)  # after the summary: it reads the log as recorded
        print(f"hexapod run: Foxglove channels added to {record}: {done.line()}", file=sys.stderr)
    return 1 if failures else 0


def clear_record(record: str, overwrite: bool) -> bool:
    """Make way for a new recording at `record`: False (and one line) if its set exists and
    may not be overwritten; with `overwrite`, the old set is removed."""
    old = set_paths(record)
    if old and not overwrite:
        files = f" and {len(old) - 1} more file(s) of its set" if len(old) > 1 else ""
        print(
            f"hexapod run: {record}{files} exists; pass --overwrite to replace it",
            file=sys.stderr,
        )
        return False
    try:
        for path in old:
            path.unlink()
        Path(record).parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"hexapod run: cannot write {record}: {exc}", file=sys.stderr)
        return False
    return True


def run_failures(summary: dict[str, Any], recorder: Child | None, log_dir: Path) -> list[str]:
    """Why a completed run does not count, one line each (none: it counts)."""
    out = []
    recording = summary["recording"]
    if recorder is not None:
        if recorder.restarts:
            out.append(
                f"the recorder died {recorder.restarts} time(s), last with "
                f"{recorder.how()}; the recording is "
                f"{len(recording['files'])} file(s); see {log_dir / 'recorder.log'}"
            )
        code = recorder.proc.returncode if recorder.proc is not None else None
        if code not in (0, None, -signal.SIGTERM):  # SIGTERM: stopped by us as it started
            out.append(
                f"the recording failed at the end ({exit_text(code)}); "
                f"see {log_dir / 'recorder.log'}"
            )
    if not recording["complete"]:
        out.append(
            f"the recording is incomplete: it misses {recording['missing_s']:g} s of sim time"
            + (f" (gaps {recording['gaps_s']} s)" if recording["gaps_s"] else "")
            + f", {recording['unfinished_files']} unfinished file(s)"
            + f", {recording['corrupt_chunks']} corrupt chunk(s)"
        )
    if summary["dropped_messages"]:
        out.append(f"{summary['dropped_messages']} messages were dropped (recorder counters)")
    return out


# What a person reads first; the whole summary goes to --summary (or stdout with --json).
HEADLINE = ("scenario", "sim_time_s", "real_time_factor", "control_rate_hz", "missed_ticks",
            "distance_m", "travel_direction_deg", "max_abs_roll_deg", "max_abs_pitch_deg",
            "body_height_error_mm", "fell", "foothold_error_mm", "terrain_height_error_mm",
            "landings", "blind_holds", "swing_collisions", "swing_clearance_short",
            "waypoints_reached",
            "waypoints_total", "cross_track_error_m", "stopped_on_stale_s", "dropped_messages",
            "restarts", "recording", "record")  # fmt: skip


def _short(value: Any) -> str:
    if isinstance(value, dict) and {"rms", "max"} <= value.keys():
        return f"rms {value['rms']}, max {value['max']}"
    if isinstance(value, dict) and {"files", "complete", "missing_s"} <= value.keys():
        state = "complete" if value["complete"] else f"incomplete, {value['missing_s']:g} s missing"
        return f"{len(value['files'])} file(s), {state}"
    return str(value)


def _restarts(summary: dict[str, Any]) -> dict[str, Any]:
    """The services that restarted during the run, with how often (for the headline)."""
    processes = summary.get("processes", {})
    return {name: p["restarts"] for name, p in processes.items() if p.get("restarts")}


def write_summary(summary: dict[str, Any], path: str | None, as_json: bool) -> None:
    text = json.dumps(summary, indent=2, sort_keys=True)
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text + "\n")
    if as_json:
        print(text)
        return
    shown = {**summary, "restarts": _restarts(summary) or "none"}
    for key in HEADLINE:
        if key in shown:
            print(f"  {key:<24} {_short(shown[key])}")
    if path:
        print(f"  {'summary':<24} {path}")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run a scenario headless in lockstep and summarise it", description=__doc__
    )
    p.add_argument("scenario", help="scenario name in scenarios/ (or a YAML path)")
    p.add_argument("--duration", type=float, help="sim seconds (default: the scenario's)")
    p.add_argument(
        "--record",
        metavar="FILE.mcap",
        help="keep the recording here (a restarted recorder adds FILE.1.mcap, ...)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing --record set (removed once the scenario and config are valid)",
    )
    p.add_argument("--summary", metavar="FILE.json", help="write the summary JSON here")
    p.add_argument(
        "--without",
        nargs="+",
        metavar="SERVICE",
        help="run without these services (e.g. --without tilt)",
    )
    p.add_argument(
        "--viz",
        action="store_true",
        help="also run the Foxglove viz service (live on its websocket; the recording gets "
        "its viz/* either way)",
    )
    p.add_argument(
        "--raw",
        action="store_true",
        help="keep --record as recorded, without the Foxglove channels made from it afterwards",
    )
    p.add_argument("--realtime", action="store_true", help="pace the sim to the wall clock")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the whole summary as JSON")
    add_config_args(p)
    p.set_defaults(func=cmd_run)
