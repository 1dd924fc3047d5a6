"""`hexapod replay FILE.mcap`: republish a recorded run on the bus, in order, with its original
timing (scaled by `--rate`) or as fast as possible (`--fast`), under the current robot id.

Every replayed sample carries the attachment `shared.runtime.REPLAY_ATTACHMENT`, which every
input declared actuating ignores (the joint commands of the sim and the hardware gateway, the
foot and tilt commands of legs); other controllers, viz and the recorder take it as live
data. `status/*` and `viz/*` are not replayed unless `--keys` asks for them: they describe
processes of the recorded run, and a live viz redraws from the replayed inputs.

`--verify SERVICE ...` instead re-runs those services on a private bus against the recorded
inputs, tick by tick, and compares their outputs with the recorded ones (`replay_verify`).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Iterable

import zenoh

from shared import keys
from shared.config import ConfigError, load_config
from shared.mcaplog import LogError, Record, Recording, suffix_of
from shared.runtime import REPLAY_ATTACHMENT, BusOptions, zenoh_config

DEFAULT_EXCLUDED = ("status/*", "viz/**")
MATCH_TIMEOUT_S = 1.0


def key_filter(patterns: list[str] | None) -> Callable[[str], bool]:
    """Whether a key suffix is replayed: it matches one of `patterns` (Zenoh key
    expressions like `sensors/*`), or, without patterns, is not status or viz."""
    if patterns:
        wanted = [zenoh.KeyExpr(p) for p in patterns]
        return lambda suffix: any(w.intersects(suffix) for w in wanted)
    excluded = [zenoh.KeyExpr(p) for p in DEFAULT_EXCLUDED]
    return lambda suffix: not any(x.intersects(suffix) for x in excluded)


class Progress:
    """A progress bar on stderr, redrawn at most 5 times a second."""

    def __init__(self) -> None:
        self._last = 0.0

    def draw(self, done: float, total: float | None, text: str, final: bool = False) -> None:
        now = time.monotonic()
        if not final and now - self._last < 0.2:
            return
        self._last = now
        bar = f"[{'#' * int(30 * min(1.0, done / total)):<30}] " if total else ""
        sys.stderr.write(f"\rreplay {bar}{text}   " + ("\n" if final else ""))
        sys.stderr.flush()


def play(
    records: Iterable[Record],
    put: Callable[[Record], None],
    rate: float | None,
    report: Callable[[float, int, bool], None],
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> int:
    """Hand each record to `put` at its recorded log time, scaled by `rate` (None: at once);
    `report(log seconds, records played, final)` after each; returns the records played."""
    t0, first, log_s, n = 0.0, None, 0.0, 0
    for rec in records:
        if first is None:
            t0, first = clock(), rec.log_time
        log_s = (rec.log_time - first) / 1e9
        if rate is not None:
            wait = t0 + log_s / rate - clock()
            if wait > 0:
                sleep(wait)
        put(rec)
        n += 1
        report(log_s, n, False)
    report(log_s, n, True)
    return n


def declare_publishers(
    session: zenoh.Session, robot: str, channels: dict[str, str], wanted: Callable[[str], bool]
) -> dict[str, zenoh.Publisher]:
    """A publisher per replayed topic (recorded topic -> publisher under `robot`), declared
    before the first sample: a fresh session learns the remote subscribers only after a
    moment, and samples put before that are lost. Waits until each has a subscriber, at most
    `MATCH_TIMEOUT_S` (keys nobody listens to never match)."""
    publishers = {
        topic: session.declare_publisher(
            f"{keys.PREFIX}/{robot}/{suffix_of(topic)}",
            encoding=zenoh.Encoding(encoding or "zenoh/bytes"),
        )
        for topic, encoding in channels.items()
        if wanted(suffix_of(topic))
    }
    deadline = time.monotonic() + MATCH_TIMEOUT_S
    while time.monotonic() < deadline and not all(
        p.matching_status.matching for p in publishers.values()
    ):
        time.sleep(0.01)
    return publishers


def robot_id(arg: str | None) -> str:
    """The robot id replayed under, by the same rule as the services."""
    return keys.robot_id(arg or os.environ.get("HEXAPOD_ROBOT") or load_config().name)


def cmd_replay(args: argparse.Namespace) -> int:
    try:
        return replay(args)
    except LogError as exc:
        print(f"\nhexapod replay: {exc}", file=sys.stderr)
        return 2


def replay(args: argparse.Namespace) -> int:
    log = Recording(args.file)
    if args.verify:
        from hexapod.replay_verify import verify

        progress = Progress()

        def on_tick(i: int, n: int) -> None:
            progress.draw(i, n, f"tick {i}/{n}", final=i == n)

        return verify(log, args.verify, args.tolerance, on_tick)
    try:
        robot = robot_id(args.robot)
    except (ConfigError, keys.RobotIdError) as exc:
        print(f"hexapod replay: {exc}", file=sys.stderr)
        return 2
    wanted = key_filter(args.keys)
    span = log.span()
    total_s = (span[2] - span[1]) / 1e9 if span else None
    of = f"/{span[0]}" if span else ""
    progress = Progress()

    def report(log_s: float, n: int, final: bool) -> None:
        text = f"{log_s:.1f}" + (f"/{total_s:.1f}" if total_s else "") + f" s  {n}{of} messages"
        progress.draw(log_s, total_s, text, final)

    channels = log.channels()
    session = zenoh.open(zenoh_config("peer", BusOptions.from_env()))
    publishers = declare_publishers(session, robot, channels, wanted)

    def put(rec: Record) -> None:
        publishers[rec.topic].put(rec.data, attachment=REPLAY_ATTACHMENT)

    records = (r for r in log.messages() if wanted(r.suffix))
    try:
        play(records, put, None if args.fast else args.rate, report)
    except KeyboardInterrupt:
        print("\nhexapod replay: interrupted", file=sys.stderr)
        return 130
    finally:
        session.close()
    for note in log.notes():
        print(f"hexapod replay: {note}", file=sys.stderr)
    return 0


def _positive(text: str) -> float:
    value = float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="republish a recorded run, or verify services against it",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "file", help="the MCAP recording (its first file: FILE.1.mcap, ... are read with it)"
    )
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--rate", type=_positive, default=1.0, help="speed factor (default 1)")
    pace.add_argument("--fast", action="store_true", help="as fast as possible")
    p.add_argument(
        "--keys",
        nargs="+",
        metavar="PATTERN",
        help="replay only keys matching these key expressions, e.g. 'sensors/*' 'clock' "
        "(default: all but status/* and viz/**)",
    )
    p.add_argument(
        "--robot", help="robot id to republish under (default: $HEXAPOD_ROBOT or the config name)"
    )
    p.add_argument(
        "--verify",
        nargs="+",
        metavar="SERVICE",
        help="re-run these services on a private bus against the recorded inputs and compare "
        "their outputs with the recorded ones; exit 1 on any difference",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=1e-9,
        help="largest accepted difference of a number in --verify (default 1e-9)",
    )
    p.set_defaults(func=cmd_replay)
