"""`hexapod run SCENARIO`: a headless lockstep run of a scenario, every service its own process
on a private bus, recorded to MCAP; the summary is computed from the recording alone."""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from hexapod import metrics
from hexapod.supervisor import ChildState, Supervisor
from hexapod.up import (
    ServiceOptions,
    add_config_args,
    add_services,
    choose_services,
    common_args,
)
from shared import keys
from shared.config import ConfigError, load_config
from shared.messages import Clock, DecodeError, decode
from shared.runtime import zenoh_config
from shared.scenario import ScenarioError, load_scenario

START_TIMEOUT_S = 90.0
RUN_FAILS = (ChildState.FAILED, ChildState.GAVE_UP)  # a child in one of them ends the run


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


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
    scenario_name: str,
    duration: float,
    record: str,
    env: dict[str, str],
    log_dir: Path,
) -> Supervisor:
    names = choose_services(None, args.without, hardware=False)
    if not args.viz and "viz" in names:
        names.remove("viz")
    sup = Supervisor(env=env, log_dir=log_dir)
    sup.add("router")
    options = ServiceOptions(scenario_name, record, duration, args.realtime, gui=False)
    add_services(sup, names, common_args(args.config, args.set), options, restart_sim=False)
    return sup


def cmd_run(args: argparse.Namespace) -> int:
    try:
        scenario = load_scenario(args.scenario)
        overrides = dict(scenario.config)
        cfg = load_config(args.config, overrides)
    except (ScenarioError, ConfigError) as exc:
        print(f"hexapod run: {exc}", file=sys.stderr)
        return 2
    args.set = [f"{k}={json.dumps(v)}" for k, v in overrides.items()] + list(args.set)
    duration = args.duration if args.duration is not None else scenario.duration_s
    workdir = Path(tempfile.mkdtemp(prefix=f"hexapod-run-{scenario.name}-"))
    record = args.record or str(workdir / "run.mcap")
    Path(record).parent.mkdir(parents=True, exist_ok=True)
    port = os.environ.get("HEXAPOD_ZENOH_PORT") or str(free_port())
    env = dict(
        os.environ, HEXAPOD_ZENOH_PORT=port, HEXAPOD_ROBOT=os.environ.get("HEXAPOD_ROBOT", cfg.name)
    )
    sup = build_supervisor(args, args.scenario, duration, record, env, workdir / "logs")
    progress = Progress(duration, enabled=not args.quiet)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    os.environ["HEXAPOD_ZENOH_PORT"] = port
    session = zenoh.open(zenoh_config("peer"))
    session.declare_subscriber(keys.key("clock", env["HEXAPOD_ROBOT"]), progress.on_clock)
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
    summary = metrics.summarize(record, cfg)
    summary["processes"] = sup.processes()
    summary["run_wall_time_s"] = round(wall, 3)
    summary["record"] = record
    write_summary(summary, args.summary, args.json)
    return 0


# What a person reads first; the whole summary goes to --summary (or stdout with --json).
HEADLINE = ("scenario", "sim_time_s", "real_time_factor", "control_rate_hz", "missed_ticks",
            "distance_m", "travel_direction_deg", "max_abs_roll_deg", "max_abs_pitch_deg",
            "body_height_error_mm", "fell", "foothold_error_mm", "terrain_height_error_mm",
            "unknown_heights", "swing_collisions", "waypoints_reached", "waypoints_total",
            "cross_track_error_m", "stopped_on_stale_s", "record")  # fmt: skip


def _short(value: Any) -> str:
    if isinstance(value, dict) and {"rms", "max"} <= value.keys():
        return f"rms {value['rms']}, max {value['max']}"
    return str(value)


def write_summary(summary: dict[str, Any], path: str | None, as_json: bool) -> None:
    text = json.dumps(summary, indent=2, sort_keys=True)
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(text + "\n")
    if as_json:
        print(text)
        return
    for key in HEADLINE:
        if key in summary:
            print(f"  {key:<24} {_short(summary[key])}")
    if path:
        print(f"  {'summary':<24} {path}")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run a scenario headless in lockstep and summarise it", description=__doc__
    )
    p.add_argument("scenario", help="scenario name in scenarios/ (or a YAML path)")
    p.add_argument("--duration", type=float, help="sim seconds (default: the scenario's)")
    p.add_argument("--record", metavar="FILE.mcap", help="keep the recording here")
    p.add_argument("--summary", metavar="FILE.json", help="write the summary JSON here")
    p.add_argument(
        "--without",
        nargs="+",
        metavar="SERVICE",
        help="run without these services (e.g. --without tilt)",
    )
    p.add_argument("--viz", action="store_true", help="also run the Foxglove viz service")
    p.add_argument("--realtime", action="store_true", help="pace the sim to the wall clock")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the whole summary as JSON")
    add_config_args(p)
    p.set_defaults(func=cmd_run)
