"""`hexapod up`: start every service as its own OS process and supervise them: a service that
dies is reported and restarted within a second; one that cannot start (a config error) is
reported and left down; Ctrl-C stops them all cleanly. Exits 0 when stopped; 2 when every
service gave up on a config or usage error, 1 when they all ended otherwise."""

from __future__ import annotations

import argparse
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from hexapod.config import check_launch_inputs
from hexapod.supervisor import HARDWARE_SERVICES, SERVICES, ChildState, Supervisor

DEFAULT_SCENARIO = "flat-straight"


def choose_services(only: list[str] | None, without: list[str] | None, hardware: bool) -> list[str]:
    """The services to start, in start order (the clock source last)."""
    pool = [s for s in SERVICES if s != "sim"] + (list(HARDWARE_SERVICES) if hardware else ["sim"])
    for name in (only or []) + (without or []):
        if name not in pool:
            raise SystemExit(f"hexapod: unknown service {name!r} (services: {', '.join(pool)})")
    chosen = [s for s in pool if not only or s in only]
    return [s for s in chosen if s not in (without or [])]


@dataclass(frozen=True)
class ServiceOptions:
    """What a run passes on to its services (`service_args`)."""

    scenario: str | None  # scenario name or file (sim, guidance, recorder)
    record: str | None  # MCAP path for the recorder (None: runs/up-<start time>.mcap)
    duration: float  # s of sim time, 0 = until stopped
    realtime: bool  # the sim paces itself to wall time
    gui: bool  # the sim opens pybullet's window


def service_args(
    name: str, common: list[str], options: ServiceOptions, wait_for: list[str]
) -> list[str]:
    """Command-line arguments of one service."""
    extra = list(common)
    o = options
    if name == "recorder":
        extra += ["--out", o.record or time.strftime("runs/up-%Y%m%d-%H%M%S.mcap")]
        extra += ["--scenario", o.scenario] if o.scenario else []
    elif name == "guidance" and o.scenario:
        extra += ["--scenario", o.scenario]
    elif name == "sim":
        extra += ["--scenario", o.scenario or DEFAULT_SCENARIO, "--duration", str(o.duration)]
        extra += ["--wait-for", ",".join(wait_for)] if wait_for else []
        extra += ["--realtime"] if o.realtime else []
        # A tick paced to the wall clock cannot wait; an unpaced lockstep run holds while the
        # recorder restarts, so nothing of it goes unrecorded.
        extra += ["--hold-for", "recorder"] if not o.realtime and "recorder" in wait_for else []
        extra += ["--gui"] if o.gui else []
    return extra


def add_services(
    sup: Supervisor,
    names: list[str],
    common: list[str],
    options: ServiceOptions,
    *,
    restart_sim: bool,
) -> None:
    """Add each service to `sup` with its arguments (`service_args`); the sim waits for the
    controllers (every service but the sim and the hardware gateway) before its first tick.
    `restart_sim` False: a sim that exits ends the run instead of being restarted."""
    controllers = [n for n in names if n not in ("sim", "hw_gateway")]
    for name in names:
        argv = service_args(name, common, options, controllers)
        sup.add(name, argv, restart=restart_sim or name != "sim")


def common_args(config: str | None, sets: list[str]) -> list[str]:
    out = ["--config", config] if config else []
    for item in sets:
        out += ["--set", item]
    return out


def add_config_args(p: argparse.ArgumentParser) -> None:
    """--config and --set, which the launcher passes on to every service."""
    p.add_argument("--config", help="robot config YAML")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override passed to every service (repeatable)",
    )


def cmd_up(args: argparse.Namespace) -> int:
    check_launch_inputs(args.config, args.set, args.scenario)  # before any service starts
    names = choose_services(args.only, args.without, args.hardware)
    sup = Supervisor()
    if not args.no_router:
        sup.add("router")
    options = ServiceOptions(args.scenario, args.record, 0.0, not args.fast, args.gui)
    add_services(sup, names, common_args(args.config, args.set), options, restart_sim=True)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    if args.record:
        Path(args.record).parent.mkdir(parents=True, exist_ok=True)
    sup.start_all()
    sup.report(f"up: {', '.join(c.name for c in sup.children)}; Ctrl-C stops")
    try:
        sup.supervise(lambda: stop.is_set() or sup.ended(names))
    finally:
        sup.report("stopping all services")
        sup.stop_all()
    return 0 if stop.is_set() else exit_code_of_ended(sup, names)


def exit_code_of_ended(sup: Supervisor, names: list[str]) -> int:
    """When every service ended by itself: 2 if they all gave up (config or usage errors),
    else 1."""
    gave_up = all(sup.child(n).state is ChildState.GAVE_UP for n in names)
    sup.report("every service " + ("gave up" if gave_up else "ended") + "; nothing left to run")
    return 2 if gave_up else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("up", help="start and supervise every service", description=__doc__)
    p.add_argument("--only", nargs="+", metavar="SERVICE", help="start only these services")
    p.add_argument("--without", nargs="+", metavar="SERVICE", help="start all but these")
    p.add_argument(
        "--hardware", action="store_true", help="the real robot: hw_gateway instead of sim"
    )
    p.add_argument(
        "--scenario",
        default=DEFAULT_SCENARIO,
        help=f"scenario for the sim and guidance (default {DEFAULT_SCENARIO})",
    )
    p.add_argument(
        "--record",
        metavar="FILE.mcap",
        help="recorder output, the first file of its set "
        "(default runs/up-<date>-<time>.mcap: one set per session)",
    )
    p.add_argument(
        "--fast",
        action="store_true",
        help="lockstep as fast as possible instead of wall-clock pacing",
    )
    p.add_argument("--gui", action="store_true", help="pybullet GUI window")
    p.add_argument(
        "--no-router",
        action="store_true",
        help="do not start the local Zenoh hub (one runs already, e.g. zenohd)",
    )
    add_config_args(p)
    p.set_defaults(func=cmd_up)
