"""Publishing a recorded run: which keys are replayed, the publishers (declared before the
first sample), the pacing by recorded log time, and the progress bar of `hexapod replay`."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable

import zenoh

from shared import keys
from shared.mcaplog import Record, suffix_of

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
