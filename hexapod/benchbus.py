"""`hexapod bench bus`: what the bus alone costs a lockstep tick, the floor under `bench chain`.

Seven processes, one per node of a `hexapod run` (sim, tilt, guidance, planner, legs, height,
recorder), open the stack's own Zenoh config (`zenoh_config`: peers around a local hub) and
exchange one tick's messages as the stack does: the keys of `TICK_KEYS` at their sizes and
periods, each published by its node in `shared/keys.py` to the nodes that key lists as its
subscribers (the recorder takes `**`), the lockstep waits of `WAITS` (sim -> tilt, guidance ->
planner -> legs -> sim). Handlers do nothing: no decode, no encode, no core, no physics, no
render. The sim paces its ticks to `--ticks-per-s` (default: what `bench chain` runs at 50 Hz on a
2-core computer; a node's wake-ups cost more CPU the longer it sleeps between them, so the rate
matters) or runs them as fast as the chain answers (0).

Reported: each node's CPU time (all its threads: Zenoh's and the Python callbacks') per tick
over the ticks after `WARM_TICKS`, and their total.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable

import zenoh

from hexapod.launch import free_port
from shared import keys
from shared.runtime import BusOptions, zenoh_config

CLOCK_NODE = "sim"
ROBOT = "bench"  # the key space of the bench's private hub
RECORDER = "recorder"
# key: (bytes, published every this many ticks), as in a flat-straight recording at 50 Hz
# (sensors/lps 10 Hz, sensors/depth 10 Hz 424x240 Z16, control/mode every timing.mode_period_s)
TICK_KEYS: dict[str, tuple[int, int]] = {
    "sensors/imu": (169, 1),
    "sensors/joints": (551, 1),
    "truth/state": (453, 1),
    "sensors/lps": (82, 5),
    "sensors/depth": (203_646, 5),
    "clock": (149, 1),
    "control/tilt": (58, 1),
    "control/motion": (71, 1),
    "guidance/progress": (125, 1),
    "control/feet": (413, 1),
    "cmd/joints": (202, 1),
    "control/mode": (50, 3),
}
# node: the keys of this tick it waits for before it publishes its own (the sim: of the last)
WAITS: dict[str, tuple[str, ...]] = {
    "sim": ("cmd/joints",),
    "tilt": ("clock", "sensors/imu"),
    "guidance": ("clock", "sensors/imu"),
    "planner": ("clock", "sensors/imu", "control/motion", "control/tilt"),
    "legs": ("clock", "control/feet", "control/tilt"),
    "height": (),
    RECORDER: (),
}
WARM_TICKS = 200
DEFAULT_TICKS = 1500
DEFAULT_TICKS_PER_S = 145.0  # `bench chain` at 50 Hz: real-time factor ~2.9 here
STAMP = struct.Struct("<q")  # a payload's first bytes: its tick
ROUTES_S = 3.0  # s the sim waits, once every node is up, for Zenoh's routes to settle


def outputs(node: str) -> list[str]:
    """The tick keys `node` publishes (`shared/keys.py`)."""
    return [k for k in TICK_KEYS if node in keys.KEYS[k].publishers]


def inputs(node: str) -> list[str]:
    """The tick keys `node` subscribes to (`shared/keys.py`; the recorder: one `**`)."""
    if node == RECORDER:
        return ["**"]
    return [k for k in TICK_KEYS if node in keys.KEYS[k].subscribers]


def _expr(suffix: str) -> str:
    return f"{keys.PREFIX}/{ROBOT}/**" if suffix == "**" else keys.key(suffix, ROBOT)


@dataclasses.dataclass
class _Node:
    """One node's null handlers: publish the tick's outputs once its waits have arrived."""

    name: str
    session: zenoh.Session
    ticks: int
    ticks_per_s: float
    done: threading.Event = dataclasses.field(default_factory=threading.Event)
    cpu: dict[str, float] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        self.pubs = {k: self.session.declare_publisher(_expr(k)) for k in outputs(self.name)}
        self.lock = threading.Lock()
        self.arrived: dict[int, set[str]] = {}
        self.t0 = 0.0

    def measure(self, tick: int) -> None:
        if tick == WARM_TICKS:
            self.cpu["start"] = time.process_time()
        elif tick == WARM_TICKS + self.ticks:
            self.cpu["end"] = time.process_time()
            self.done.set()

    def emit(self, tick: int) -> None:
        for k, pub in self.pubs.items():
            size, every = TICK_KEYS[k]
            if tick % every == 0:
                pub.put(STAMP.pack(tick) + bytes(size - STAMP.size))
        if WAITS[self.name]:
            self.measure(tick)

    def handler(self, key: str) -> Callable[[zenoh.Sample], None]:
        waits, clock = WAITS[self.name], keys.key("clock", ROBOT)

        def on(sample: zenoh.Sample) -> None:
            (tick,) = STAMP.unpack_from(sample.payload.to_bytes())
            if self.done.is_set():
                return  # measured: the chain stops here
            if not waits:  # the recorder and height: a tick is its clock
                if key == "clock" or (key == "**" and str(sample.key_expr) == clock):
                    self.measure(tick)
                return
            if key not in waits:
                return
            with self.lock:
                got = self.arrived.setdefault(tick, set())
                got.add(key)
                if len(got) < len(waits):
                    return
                del self.arrived[tick]
            if self.name == CLOCK_NODE:
                tick += 1
                if self.ticks_per_s > 0:
                    time.sleep(max(0.0, self.t0 + tick / self.ticks_per_s - time.perf_counter()))
            self.emit(tick)

        return on


def run_node(name: str, port: int, ticks: int, ticks_per_s: float) -> None:
    """A node's process: serve until its last measured tick, print its CPU as JSON."""
    session = zenoh.open(zenoh_config("peer", BusOptions(hub_port=port, robot=ROBOT)))
    node = _Node(name, session, ticks, ticks_per_s)
    subs = [session.declare_subscriber(_expr(k), node.handler(k)) for k in inputs(name)]
    if name == CLOCK_NODE:
        time.sleep(ROUTES_S)
        node.t0 = time.perf_counter()
        node.emit(0)
    finished = node.done.wait(60 + 2 * ticks / max(ticks_per_s, 100.0))
    print(
        json.dumps(
            {"node": name, "cpu_s": node.cpu["end"] - node.cpu["start"] if finished else None}
        )
    )
    sys.stdout.flush()
    time.sleep(1.0)  # the last puts leave before the session goes
    del subs
    os._exit(0 if finished else 1)


def run(ticks: int, ticks_per_s: float) -> dict[str, object]:
    """Start the hub and the nodes (the clock last), collect their CPU per tick."""
    port = free_port()
    hub = zenoh.open(zenoh_config("router", BusOptions(hub_port=port)))
    argv = [sys.executable, "-m", "hexapod.benchbus", "--node"]
    names = [n for n in WAITS if n != CLOCK_NODE] + [CLOCK_NODE]
    procs = {}
    for n in names:
        if n == CLOCK_NODE:
            time.sleep(1.0)  # the others' subscribers are declared
        procs[n] = subprocess.Popen(
            [
                *argv,
                n,
                "--port",
                str(port),
                "--ticks",
                str(ticks),
                "--ticks-per-s",
                str(ticks_per_s),
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
    cpu = {}
    for n, p in procs.items():
        out, _ = p.communicate()
        cpu[n] = json.loads(out.splitlines()[-1])["cpu_s"] if out.strip() else None
        if cpu[n] is None:
            print(f"bench bus: {n} measured nothing (exit {p.returncode})", file=sys.stderr)
    hub.close()
    per_tick = {n: None if c is None else round(c / ticks * 1000, 3) for n, c in cpu.items()}
    known = [v for v in per_tick.values() if v is not None]
    return {
        "ticks": ticks,
        "ticks_per_s": ticks_per_s,
        "ms_per_tick": per_tick,
        "total_ms_per_tick": round(sum(known), 3) if len(known) == len(per_tick) else None,
    }


def add_args(p: argparse.ArgumentParser) -> None:
    """The options of `hexapod bench bus`."""
    p.add_argument("--ticks", type=int, default=DEFAULT_TICKS, help="ticks measured (%(default)s)")
    p.add_argument(
        "--ticks-per-s",
        type=float,
        default=DEFAULT_TICKS_PER_S,
        help="the sim's tick rate; 0: as fast as the chain answers (default %(default)s)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON document")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="hexapod bench bus",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_args(p)
    p.add_argument("--node", help=argparse.SUPPRESS)
    p.add_argument("--port", type=int, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.ticks < 1 or args.ticks_per_s < 0:
        p.error("--ticks must be at least 1 and --ticks-per-s at least 0")
    if args.node:
        run_node(args.node, args.port, args.ticks, args.ticks_per_s)
    result = run(args.ticks, args.ticks_per_s)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        for n, v in result["ms_per_tick"].items():  # type: ignore[attr-defined]
            print(f"  {n:<10}{'-' if v is None else f'{v:.3f}':>8} ms/tick")
        print(f"  {'total':<10}{_cell(result['total_ms_per_tick']):>8} ms/tick "
              f"over {args.ticks} ticks at {args.ticks_per_s:g} ticks/s")  # fmt: skip
    return 0 if result["total_ms_per_tick"] is not None else 1


def _cell(v: object) -> str:
    return "-" if v is None else f"{v:.3f}"


if __name__ == "__main__":
    sys.exit(main())
