"""The service runtime: what every service node shares (design points 3, 4 and 7).

A node owns one Zenoh session (peer mode, connecting to the local hub `hexapod router`,
multicast off; `ZENOH_CONFIG` or `--zenoh-config` replaces all of that with a config file).
It declares

- inputs (`node.subscribe`): decoded and schema-checked on arrival; a malformed payload is
  counted in `decode_errors`, logged and dropped, and so is one stamped far ahead of the
  node's bus time (`future_stamps`, `FUTURE_WINDOW_S`), and one of a commanding key (`lock_on`:
  cmd/joints, control/mode) from another process than the commander the node locked on to
  (`foreign_commands`, `Node.commanded_by`). Each input keeps its latest messages,
  knows its maximum age and declares its `Timing`: which of its messages a tick takes;
- outputs and handlers: one `Service` (`Node.serve`), whose tick, event and step handlers run
  on the node's main thread, never on a Zenoh thread, get their tick's inputs resolved by
  their declared timing (`Tick`, waiting in lockstep) and return the messages to publish
  (msgpack with encoding `application/msgpack;<MessageName>`). If a newer message of the same
  trigger arrives before the handler took the older one, the older is dropped and counted in
  `overruns`, except lockstep clock ticks, which are all handled in order; a request/reply
  round trip is declared (`Node.exchange`, `Tick.ask`);
- a liveliness token `alive/<service>` and a status message about once a second (every
  `STARTUP_STATUS_PERIOD_S` in its first `STARTUP_S`, so that a waiting sim hears it soon);
- clock epochs: when the bus clock goes back (a restarted sim starts again at 0), every input
  forgets the messages of the old epoch and every `node.per_epoch` object (a core that keeps
  stamps: estimators, filters, integrators) is built anew, before the first tick of the new
  epoch is handled (counted in `clock_epochs`).

SIGTERM and SIGINT stop the main loop; the session closes cleanly. An exception in a handler
is fatal: logged, exit code 1, so a supervisor restarts the service.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import enum
import logging
import math
import os
import queue
import signal
import struct
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Generic, TypeVar

import zenoh

from shared import keys
from shared.command_lock import CommandLock
from shared.config import ConfigError, RobotConfig, load_config
from shared.messages import Clock, DecodeError, Message, ServiceStatus, decode
from shared.safeyaml import YamlError, key_name, load_yaml, one_line, short_repr
from shared.scenario import ScenarioError

M = TypeVar("M", bound=Message)
T = TypeVar("T")
REPLAY_ATTACHMENT = b"replay"
# Attachment of a live sample: publisher id (one per process, `Node.source_id`), sequence number.
SEQUENCE = struct.Struct("<IQ")


def sequence_of(attachment: bytes) -> tuple[int, int] | None:
    """(publisher id, sequence number) of a live sample's attachment, else None."""
    return SEQUENCE.unpack(attachment) if len(attachment) == SEQUENCE.size else None


DEFAULT_HUB_PORT = 7447
RECONNECT_MAX_MS = 1000  # ms: the longest wait between two tries to reach a lost hub or router
STATUS_PERIOD_S = 1.0
# s: a node's status period in its first STARTUP_S after going alive. The sim starts a run once
# it has heard every service's status (its subscriptions have reached the sim by then), and a
# service that starts after the sim learns the sim's subscription only ~0.5 s after going alive
# (measured on loopback): its statuses before then reach nobody.
STARTUP_STATUS_PERIOD_S = 0.05
STARTUP_S = 2.0
_STAMP_EPS = 1e-6
# s: a message stamped further than this ahead of the bus (the highest clock stamp received) is
# dropped and counted (`future_stamps`): it would pass every age check and satisfy every
# lockstep wait until bus time caught up. In the sim, sensors and outputs run at most one
# period (20 ms) ahead of the clock that arrives; on hardware, bus time is wall time and the
# services share one host (NTP-disciplined across hosts: milliseconds). 1 s leaves room for
# delivery jitter and still refuses the wild stamps of a careless or crafted publisher. A clock
# far ahead of the highest clock so far is dropped as well: it would be a tick of the far future.
FUTURE_WINDOW_S = 1.0
HISTORY = 8  # messages an input keeps for `Input.at`
# Clocks a service must have been alive for before a lockstep wait waits for it: one that joins
# a running chain answers from the first clock it receives, and the clock under way when it
# joined may never reach it (nor a newer one, while the chain waits for it).
JOIN_CLOCKS = 2


@dataclasses.dataclass(frozen=True)
class BusOptions:
    """Where a process meets the bus. Read from the environment once, at the entry point
    (`from_env`: `service_main`, the CLI), and passed down; nothing below reads it."""

    hub_port: int = DEFAULT_HUB_PORT  # the local hub (`hexapod router`) every peer connects to
    robot: str | None = None  # robot id in the key space (None: the config's name)
    zenoh_config: str | None = None  # a Zenoh config file replacing the loopback defaults
    supervisor_pid: int | None = None  # the supervisor this process ends with

    @classmethod
    def from_env(cls, env: Mapping[str, str] = os.environ) -> BusOptions:
        """`HEXAPOD_ZENOH_PORT`, `HEXAPOD_ROBOT`, `ZENOH_CONFIG`, `HEXAPOD_SUPERVISOR_PID`."""
        port, pid = env.get("HEXAPOD_ZENOH_PORT"), env.get("HEXAPOD_SUPERVISOR_PID")
        for var, text in (("HEXAPOD_ZENOH_PORT", port), ("HEXAPOD_SUPERVISOR_PID", pid)):
            if text is not None and not (text.isdigit() and 0 < int(text) < 2**31):
                raise ConfigError(f"${var}: expected a positive integer, got {short_repr(text)}")
        if port is not None and int(port) > 65535:
            raise ConfigError(f"$HEXAPOD_ZENOH_PORT: expected a port 1-65535, got {port}")
        return cls(
            hub_port=DEFAULT_HUB_PORT if port is None else int(port),
            robot=env.get("HEXAPOD_ROBOT") or None,
            zenoh_config=env.get("ZENOH_CONFIG") or None,
            supervisor_pid=None if pid is None else int(pid),
        )

    @property
    def hub(self) -> str:
        return f"tcp/127.0.0.1:{self.hub_port}"

    def orphaned(self) -> bool:
        """True when this process was started by a supervisor that is gone: supervised
        processes end with their supervisor instead of lingering."""
        return self.supervisor_pid is not None and os.getppid() != self.supervisor_pid


def _in_order(msg: Message) -> bool:
    """Lockstep ticks are all handled, in order (a skipped tick would change the result);
    anything else is conflated when the handler falls behind (on hardware a stale tick is
    worth nothing)."""
    return isinstance(msg, Clock) and msg.lockstep


def zenoh_config(mode: str, bus: BusOptions) -> zenoh.Config:
    """Zenoh config: `bus.zenoh_config` if given, else loopback defaults around its hub."""
    if bus.zenoh_config:
        return zenoh.Config.from_file(bus.zenoh_config)
    c = zenoh.Config()
    c.insert_json5("mode", f'"{mode}"')
    c.insert_json5("scouting/multicast/enabled", "false")
    if mode == "router":
        c.insert_json5("listen/endpoints", f'["{bus.hub}"]')
    else:
        c.insert_json5("connect/endpoints", f'["{bus.hub}"]')
        c.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
        c.insert_json5("scouting/gossip/enabled", "true")
        # A restarted hub is rejoined within a second, not after up to 4 s of back-off.
        c.insert_json5("connect/retry", f'{{"period_max_ms": {RECONNECT_MAX_MS}}}')
    # A frozen peer is declared gone after ~0.9 x lease (REFERENCE.md); 2 s, not 10 s.
    c.insert_json5("transport/link/tx/lease", "2000")
    return c


# s: how long a fresh session gathers the liveliness tokens on the bus. Its first liveliness
# get may answer nothing (measured on loopback: tokens known after 1-12 ms, a get right after
# open empty about one time in four).
ALIVE_SETTLE_S = 0.3
LIVELINESS_TIMEOUT_S = 2.0  # s, of one liveliness get


def alive_services(session: zenoh.Session, robot: str, settle_s: float = 0.0) -> set[str]:
    """The services of `robot` whose liveliness token (`alive/<service>`) is on the bus: one
    get, or for `settle_s` a history subscriber and a get every 50 ms, united."""
    key = keys.alive_key("*", robot)
    found: set[str] = set()

    def on_token(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            found.add(str(sample.key_expr).rsplit("/", 1)[-1])

    sub = session.liveliness().declare_subscriber(key, on_token, history=True)
    deadline = time.monotonic() + settle_s
    try:
        while True:
            replies = session.liveliness().get(key, timeout=LIVELINESS_TIMEOUT_S)
            found.update(str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok)
            if time.monotonic() >= deadline:
                return set(found)
            time.sleep(0.05)
    finally:
        sub.undeclare()


def clock_sources_alive(session: zenoh.Session, robot: str, settle_s: float = 0.0) -> list[str]:
    """The clock sources (sim, hw_gateway) of `robot` alive on the bus: one at most."""
    return sorted(alive_services(session, robot, settle_s) & set(keys.CLOCK_SOURCES))


class Counters:
    """Thread-safe named counters, reported in the status message."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._c: collections.Counter[str] = collections.Counter()

    def add(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._c[name] += n

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self._c)

    def __getitem__(self, name: str) -> int:
        with self._lock:
            return self._c[name]


class Timing(enum.Enum):
    """Which message of an input belongs to a tick: declared once, when the input is
    subscribed (`Node.subscribe`), and resolved by the runtime (`Tick`), never at the call site.
    Off lockstep (hardware) every timing takes the latest message."""

    # A sensor key: exactly the sample the tick's clock lists in `sources`; any other key: the
    # message stamped with the tick. Waited for in lockstep.
    THIS_TICK = "this_tick"
    # The message stamped with the previous tick: a side input read one tick late keeps its
    # producer off the tick's critical path and the result deterministic. Waited for.
    PREVIOUS_TICK = "previous_tick"
    # The latest message, never waited for: events (missions), replies, what viz draws.
    LATEST = "latest"


class Input(Generic[M]):
    """One subscribed key: its latest message, its maximum age, its declared `Timing`."""

    def __init__(
        self,
        node: Node,
        suffix: str,
        spec: keys.KeySpec,
        max_age_s: float | None,
        actuating: bool,
        timing: Timing = Timing.LATEST,
        lock_on: bool = False,
    ) -> None:
        self.node = node
        self.suffix = suffix
        self.spec = spec
        self.max_age_s = max_age_s
        self.actuating = actuating or lock_on
        # The commander this input obeys alone (`Node.commanded_by`): its key's publisher.
        self.commander = spec.publishers[0] if lock_on else None
        self.timing = timing
        self.sensor = bool(set(spec.publishers) & set(keys.CLOCK_SOURCES))
        self._clock = issubclass(spec.message, Clock)  # told once, not per sample
        self.latest: M | None = None
        self._history: collections.deque[M] = collections.deque(maxlen=HISTORY)
        self.received = 0
        self._cond = threading.Condition()
        self._listeners: list[Callable[[M], None]] = []

    def _on_sample(self, sample: zenoh.Sample) -> None:
        node = self.node
        node.counters.add("msgs_in")
        attachment = sample.attachment
        if (
            self.actuating
            and attachment is not None
            and (attachment.to_bytes() == REPLAY_ATTACHMENT)
        ):
            node.counters.add("replayed_ignored")
            return
        try:
            msg = decode(self.spec.message, sample.payload.to_bytes())
        except DecodeError as exc:
            node.counters.add("decode_errors")
            node.log_limited(f"decode:{self.suffix}", f"dropped a malformed {self.suffix}: {exc}")
            return
        if self.commander is not None and not node.commanded_by(self.commander, attachment):
            node.counters.add("foreign_commands")
            node.log_limited(
                f"foreign:{self.suffix}",
                f"dropped a {self.suffix} from another publisher than the {self.commander} "
                "service locked on to",
            )
            return
        if self._clock and node.foreign_clock(attachment):
            node.counters.add("foreign_clocks")
            node.log_limited("foreign-clock", "dropped a clock from a second clock source")
            return
        if node.from_the_future(msg):
            node.counters.add("future_stamps")
            node.log_limited(
                f"future:{self.suffix}",
                f"dropped a {self.suffix} stamped {msg.stamp:.3f} s, ahead of bus time "
                f"{node.bus_time:.3f} s",
            )
            return
        # Listeners first: whoever sees the message as `latest` may rely on them having run.
        for fn in self._listeners:
            fn(msg)
        with self._cond:
            self.latest = msg
            self._history.append(msg)
            self.received += 1
            self._cond.notify_all()

    def age(self, now: float) -> float:
        """Bus-time age of the latest message (inf if none)."""
        return float("inf") if self.latest is None else now - self.latest.stamp

    def fresh(self, now: float) -> M | None:
        """The latest message if it is within its maximum age at bus time `now`, else None
        (and a `stale_<key>` count)."""
        return self.check_age(self.latest, now)

    def check_age(self, msg: M | None, now: float) -> M | None:
        """`msg` if it is within this input's maximum age at bus time `now`, else None."""
        if msg is not None and (self.max_age_s is None or now - msg.stamp <= self.max_age_s):
            return msg
        self.node.counters.add("stale_inputs")
        self.node.counters.add(f"stale:{self.suffix}")
        return None

    def publisher_alive(self) -> bool:
        return any(p in self.node.alive for p in self.spec.publishers)

    def publisher_in_chain(self) -> bool:
        """A publisher is alive and has been for `JOIN_CLOCKS` clocks (`Node.in_chain`)."""
        return any(self.node.in_chain(p) for p in self.spec.publishers)

    def wait_stamp(self, stamp: float, timeout_s: float | None = None) -> M | None:
        """Block until a message stamped at or after `stamp` is among the last HISTORY arrived
        (not only the latest: a late one stamped in the past would hold the wait until the
        publisher's next message, which the waiting chain never asks for), as long as its publisher
        is alive and in the chain (`Node.in_chain`), however slow a loaded machine makes it; at
        most `timeout_s` (default `timing.sync_timeout_s`, a bound for a frozen-but-alive
        peer only: then a `sync_timeouts` count). Returns the latest. A publisher that is gone
        or has only just joined is not waited for, nor anything while this node settles into a
        running chain (`Node.settling`) or once it is stopping."""
        timeout_s = self.node.cfg.timing.sync_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        with self._cond:
            # Newest first: the one stamped at or after `stamp` is most often the last arrived.
            while all(msg.stamp < stamp - _STAMP_EPS for msg in reversed(self._history)):
                left = deadline - time.monotonic()
                if not self.publisher_in_chain() or self.node.settling or self.node.stopping:
                    break
                if left <= 0:
                    self.node.counters.add("sync_timeouts")
                    self.node.counters.add(f"sync_timeout:{self.suffix}")
                    break
                self._cond.wait(min(left, 0.05))
            return self.latest

    def forget_after(self, stamp: float) -> None:
        """Drop the messages stamped after `stamp`: at a new clock epoch they are the old
        epoch's, and a waiter would take them for this tick's."""
        with self._cond:
            kept = [msg for msg in self._history if msg.stamp <= stamp + _STAMP_EPS]
            self._history = collections.deque(kept, maxlen=HISTORY)
            if self.latest is not None and self.latest.stamp > stamp + _STAMP_EPS:
                self.latest = kept[-1] if kept else None

    def of_tick(self, clock: Clock, timeout_s: float | None = None) -> M | None:
        """This input's message of `clock`'s tick by its declared timing (`Timing`), None when
        there is none or it is stale (design points 4 and 7). Lockstep waits: `at`."""
        if not clock.lockstep or self.timing is Timing.LATEST:
            msg = self.latest
        elif self.timing is Timing.PREVIOUS_TICK:
            msg = self.at(clock.stamp - clock.period_s, timeout_s)
        elif self.sensor:
            stamp = clock.sources.get(self.suffix)  # none listed: none published yet
            if stamp is None:
                msg = None
            else:  # one published before this node settled may never come: not waited for
                msg = self.at(stamp, timeout_s, wait=stamp > self.node.settled_stamp)
        else:
            msg = self.at(clock.stamp, timeout_s)
        return self.check_age(msg, clock.stamp)

    def listen(self, fn: Callable[[M], None]) -> None:
        """Call `fn(msg)` on the receiving thread for each message, before the message becomes
        `latest` (so a waiter that sees it knows `fn` has run). `fn` must be quick and
        thread-safe; handlers that do real work belong on the main thread (`Node.on`)."""
        self._listeners.append(fn)

    def at(self, stamp: float, timeout_s: float | None = None, wait: bool = True) -> M | None:
        """The message with the highest stamp at or before `stamp` (of equal stamps the last to
        arrive), once one stamped at or after it has arrived (see `wait_stamp`): the same
        message whatever the arrival timing, and a late one stamped in the past hides nothing.
        `wait=False`: what has arrived, at once."""
        if wait:
            self.wait_stamp(stamp, timeout_s)
        best = None
        with self._cond:
            for msg in reversed(self._history):
                if msg.stamp <= stamp + _STAMP_EPS and (best is None or msg.stamp > best.stamp):
                    best = msg
        return best


class Output(Generic[M]):
    """A declared publisher for one key."""

    def __init__(self, node: Node, suffix: str, spec: keys.KeySpec, full_key: str) -> None:
        self.node = node
        self.spec = spec
        self.key = full_key
        enc = zenoh.Encoding("application/msgpack").with_schema(spec.message.NAME)
        # Block, not drop, on a full queue: in lockstep one lost sample (a clock seen missing
        # under load in CI) holds the chain until timing.lockstep_timeout_s.
        self._pub = node.session.declare_publisher(
            full_key, encoding=enc, congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._source = node.source_id
        self._sn = 0
        self._clock = issubclass(spec.message, Clock)

    def put(self, msg: M, attachment: bytes | None = None) -> None:
        if not isinstance(msg, self.spec.message):
            raise TypeError(f"{self.key} carries {self.spec.message.NAME}, not {type(msg)}")
        # A sequence number per publisher lets the recorder count samples lost on the bus. In
        # the attachment, not zenoh.SourceInfo: that cost the control chain a quarter of its
        # speed (real-time factor 2.1 -> 1.5 measured). Replayed samples carry the marker.
        if attachment is None:
            attachment = SEQUENCE.pack(self._source, self._sn)
            self._sn += 1
        self._pub.put(msg.encode(), attachment=attachment)
        self.node.counters.add("msgs_out")
        if self._clock:
            self.node.saw_clock()


class Exchange(Generic[M]):
    """A declared request/reply round trip (`Node.exchange`): the request goes out on one key,
    the reply, stamped with the request's stamp, comes back on another. In lockstep `Tick.ask`
    waits for the reply within the tick; a reply that comes later (off lockstep, or after a
    timeout) reaches the service's handler for `replies`, once."""

    def __init__(self, request: Output[Any], replies: Input[M]) -> None:
        self.request = request
        self.replies = replies
        self.answered: Message | None = None  # the reply a tick took: not handled again


class Tick:
    """The inputs of one tick, each resolved by its declared `Timing` on first access (so a
    handler waits only for what it reads) and then kept: `tick[inp]`. `clock` is the tick's
    clock: the trigger itself, or for an event the clock stamped with the event (None when
    there is none). `timeout_s` bounds each lockstep wait (default `timing.sync_timeout_s`)."""

    def __init__(
        self,
        node: Node,
        clock: Clock | None = None,
        *,
        stamp: float | None = None,
        timeout_s: float | None = None,
    ) -> None:
        self.node = node
        self._clock = clock
        self._stamp = stamp if clock is None else clock.stamp
        self._timeout_s = timeout_s
        self._got: dict[int, Any] = {}

    @property
    def clock(self) -> Clock | None:
        if self._clock is None and self._stamp is not None and self.node.clock_input is not None:
            self._clock = self.node.clock_input.at(self._stamp)
        return self._clock

    def __getitem__(self, inp: Input[M]) -> M | None:
        if id(inp) not in self._got:
            clock = self.clock
            if clock is not None:
                self._got[id(inp)] = inp.of_tick(clock, self._timeout_s)
            elif self._stamp is not None:  # no clock heard: as off lockstep
                self._got[id(inp)] = inp.check_age(inp.latest, self._stamp)
            else:
                self._got[id(inp)] = inp.latest
        return self._got[id(inp)]

    def resolve(self, *inputs: Input[Any]) -> list[Any]:
        """`[tick[inp] for inp in inputs]`: also a history input's wait until it is complete."""
        return [self[inp] for inp in inputs]

    def ask(self, exchange: Exchange[M], request: Message) -> M | None:
        """Publish `request`; in lockstep wait for its reply (while the replier is alive and in
        the chain, like every lockstep wait) and return it, off lockstep None (the reply
        reaches the `replies` handler when it comes)."""
        exchange.request.put(request)
        clock = self.clock
        if clock is None or not clock.lockstep:
            return None
        reply = exchange.replies.wait_stamp(request.stamp, self._timeout_s)
        exchange.answered = reply
        return reply


Handler = Callable[[Any, Tick], Iterable[Message] | None]


@dataclasses.dataclass
class Service:
    """What a node does, in one shape for every service (docs/architecture.md, "A node"):

    - `tick(tick)`: called for each clock tick (lockstep ticks all, in order; others conflated)
      with the tick's inputs resolved by their declared timing; returns the messages to publish,
      each on the declared output that carries its type;
    - `on[input](msg, tick)`: called for each message of an event input (conflated), `tick`
      resolving inputs at the message's stamp; returns messages to publish too;
    - `step()`: a clock source's own loop body (sim, gateway, recorder): called until the node
      stops, does its own waiting, returns the messages to publish.
    `outputs` are the keys the service publishes (`shared.keys`), one per message type."""

    outputs: Sequence[str] = ()
    tick: Callable[[Tick], Iterable[Message] | None] | None = None
    on: Mapping[Input[Any], Handler] = dataclasses.field(default_factory=dict)
    step: Callable[[], Iterable[Message] | None] | None = None


class PerEpoch(Generic[T]):
    """An object that lives for one clock epoch (`Node.per_epoch`): `current`, built anew by
    its factory when the bus clock starts a new epoch."""

    def __init__(self, factory: Callable[[], T]) -> None:
        self._factory = factory
        self.current = factory()

    def renew(self) -> None:
        self.current = self._factory()


class Node:
    """A service process on the bus; see the module docstring."""

    def __init__(
        self,
        name: str,
        cfg: RobotConfig,
        bus: BusOptions = BusOptions(),
    ) -> None:
        self.name = name
        self.cfg = cfg
        self.bus = bus
        self.robot = bus.robot or cfg.name
        self.log = logging.getLogger(name)
        self.counters = Counters()
        self.state = "starting"
        self.details: dict[str, Any] = {}
        self._bus_time = 0.0
        self.bus_time_known = False  # no future-stamp checks before the first bus time
        self._clock_high: float | None = None  # s, highest clock stamp received
        self._clock_lock = threading.Lock()
        self._clock_source: int | None = None  # publisher id of the clock followed
        self._clock_locked = False  # a clock source is followed
        self._command_locks: dict[str, CommandLock] = {}  # commander service -> its lock
        # This process's publisher id in every live sample's attachment (os.urandom: no
        # `random` module to import): tells it from a restarted one and from any other.
        self.source_id = int.from_bytes(os.urandom(4), "little")
        self.alive: set[str] = set()
        self._clocks_seen = 0  # clock messages this node published or received
        self._joined: dict[str, float] = {}  # service -> _clocks_seen when it went alive
        self._inputs: list[Input[Any]] = []
        self.clock_input: Input[Clock] | None = None
        self._routes: dict[type, Output[Any]] = {}
        self._exchanges: list[Exchange[Any]] = []
        self._step: Callable[[], Iterable[Message] | None] | None = None
        self._per_epoch: list[PerEpoch[Any]] = []
        self._clock_stamp: float | None = None  # s, of the latest tick handled
        self._first_tick: int | None = None  # of this node's clock epoch
        self._ticks = 0  # clock ticks handled in this epoch
        # Stamp of the tick that ended this node's settling (`settling`); -inf from the epoch's
        # first tick. A sample a later clock lists but stamped before it may have been published
        # before this node's subscriptions reached the sim (a slow sensor's latest sample can be
        # several ticks old): not waited for, or the chain would stall for `sync_timeout_s`.
        self.settled_stamp = -math.inf
        self._stop = threading.Event()
        self._close_lock = threading.Lock()
        self._started = time.monotonic()
        # Trigger events for the main thread, [slot, fn, msg] (None: wake up to stop), and the
        # newest queued entry per slot. A SimpleQueue's put and get are C, not Python code
        # around a Condition: one of each per message handled.
        self._events: queue.SimpleQueue[list[Any] | None] = queue.SimpleQueue()
        self._pending: dict[int, list[Any]] = {}
        self._pending_lock = threading.Lock()
        self._limited: dict[str, float] = {}
        self._shutdown_hooks: list[Callable[[], None]] = []
        self.session = zenoh.open(zenoh_config("peer", bus))
        self._subs: list[Any] = []
        self._subs.append(
            self.session.liveliness().declare_subscriber(
                keys.alive_key("*", self.robot), self._on_alive, history=True
            )
        )
        self._token: Any = None
        self._status_pub = self.session.declare_publisher(
            keys.status_key(name, self.robot),
            encoding=zenoh.Encoding("application/msgpack").with_schema(ServiceStatus.NAME),
        )

    def foreign_clock(self, attachment: zenoh.ZBytes | None) -> bool:
        """True for a clock from another publisher than the one this node follows: one clock
        source per robot. The first clock heard picks the source, which is followed until its
        service (sim or hw_gateway) leaves the bus; a clock without a sequence attachment (a
        replay, a hand-made put) is followed only while no live publisher's clock was heard.
        A forged clock at 0 made every controller start a new epoch and stalled the chain."""
        seq = None if attachment is None else sequence_of(attachment.to_bytes())
        source = None if seq is None else seq[0]
        with self._clock_lock:
            if not self._clock_locked or (self._clock_source is None and source is not None):
                self._clock_source, self._clock_locked = source, True
            return source != self._clock_source

    def commanded_by(self, commander: str, attachment: zenoh.ZBytes | None) -> bool:
        """Whether a sample of an input subscribed with `lock_on` is obeyed: it comes from the
        process of `commander` (legs) this node locked on to (`CommandLock`: the first live
        publisher heard, followed until that service's liveliness token drops)."""
        seq = None if attachment is None else sequence_of(attachment.to_bytes())
        with self._clock_lock:
            lock = self._command_locks.setdefault(commander, CommandLock())
            locks = lock.locks
            admitted = lock.admit(None if seq is None else seq[0])
            if lock.locks > locks:
                self.counters.add("command_locks")
        return admitted

    def from_the_future(self, msg: Message) -> bool:
        """True for a message stamped more than FUTURE_WINDOW_S ahead of the bus: of the
        highest clock stamp received so far (on arrival, not as handled: a node busy with a
        depth frame lags many ticks behind its clock) or, with no clock input, of the bus time
        the node set itself (the sim). A clock below the highest is a new epoch (a restarted
        sim) and taken. Status is wall time: never from the future."""
        if isinstance(msg, ServiceStatus):
            return False
        high = self._clock_high
        if isinstance(msg, Clock):
            with self._clock_lock:  # clocks may arrive on several Zenoh threads
                high = self._clock_high
                if high is not None and msg.stamp > high + FUTURE_WINDOW_S:
                    return True
                self._clock_high = msg.stamp if high is None else max(high, msg.stamp)
                return False
        if high is None and not self.bus_time_known:
            return False
        now = max(self._bus_time, high) if high is not None else self._bus_time
        return msg.stamp > now + FUTURE_WINDOW_S

    @property
    def bus_time(self) -> float:
        """The latest bus time (s) this node handled: its clock's, or the sim's own."""
        return self._bus_time

    @bus_time.setter
    def bus_time(self, stamp: float) -> None:
        self._bus_time = stamp
        self.bus_time_known = True

    # --- bus wiring -----------------------------------------------------------------------

    def key(self, suffix: str) -> str:
        return keys.key(suffix, self.robot)

    def subscribe(
        self,
        suffix: str,
        timing: Timing = Timing.LATEST,
        *,
        max_age_s: float | None = None,
        actuating: bool = False,
        lock_on: bool = False,
    ) -> Input[Any]:
        """Subscribe to a key of the table, declaring which of its messages a tick takes
        (`Timing`) and its maximum age; `actuating` inputs ignore replayed samples; `lock_on`
        ones (actuating too) obey only the key's publisher service they locked on to
        (`commanded_by`), and count the samples of any other in `foreign_commands`."""
        spec = keys.KEYS[suffix]
        inp: Input[Any] = Input(self, suffix, spec, max_age_s, actuating, timing, lock_on)
        self._inputs.append(inp)
        self._subs.append(self.session.declare_subscriber(self.key(suffix), inp._on_sample))
        if suffix == "clock":
            inp.listen(lambda _: self.saw_clock())
            self.clock_input = inp
        return inp

    def publisher(self, suffix: str) -> Output[Any]:
        return Output(self, suffix, keys.KEYS[suffix], self.key(suffix))

    def exchange(self, request: str, reply: str) -> Exchange[Any]:
        """Declare a request/reply round trip (`Exchange`, `Tick.ask`)."""
        x: Exchange[Any] = Exchange(self.publisher(request), self.subscribe(reply))
        self._exchanges.append(x)
        return x

    def publish(self, messages: Iterable[Message] | None) -> None:
        """Publish each message on the declared output (`Service.outputs`) of its type."""
        for msg in messages or ():
            out = self._routes.get(type(msg))
            if out is None:
                raise TypeError(f"{self.name} declares no output for {type(msg).__name__}")
            out.put(msg)

    def serve(self, service: Service) -> None:
        """Wire `service` to the bus: its outputs, its tick on the clock, its event handlers."""
        for suffix in service.outputs:
            out = self.publisher(suffix)
            if out.spec.message in self._routes:
                raise ValueError(f"{self.name}: two outputs carry {out.spec.message.NAME}")
            self._routes[out.spec.message] = out
        if service.tick is not None:
            tick_fn = service.tick
            self._on_clock(lambda clock: self.publish(tick_fn(Tick(self, clock))))
        elif any(i.timing is not Timing.LATEST for i in self._inputs):
            # Events resolve their inputs at the clock of their stamp: the clock's epochs and
            # this node's settling into a running chain count for them as for ticks. A `step`
            # loop handles no events (its clock would queue up unread): the input alone.
            if service.step is None:
                self._on_clock(lambda _clock: None)
            elif self.clock_input is None:
                self.subscribe("clock")
        for inp, handler in service.on.items():
            self._on(inp, self._event(inp, handler))
        self._step = service.step

    def _event(self, inp: Input[M], handler: Handler) -> Callable[[M], None]:
        answered = [x for x in self._exchanges if x.replies is inp]

        def run(msg: M) -> None:
            if any(x.answered is msg for x in answered):
                return  # the tick that asked took this reply already
            self.publish(handler(msg, Tick(self, stamp=msg.stamp)))

        return run

    def _on(self, inp: Input[M], handler: Callable[[M], None]) -> None:
        """Run `handler(msg)` on the main thread for each message of `inp` (conflated)."""
        slot = id(inp)

        def enqueue(msg: M) -> None:
            with self._pending_lock:
                entry = self._pending.get(slot)
                if entry is not None and not _in_order(msg):
                    self.counters.add("overruns")
                    entry[2] = msg  # conflated: only the newest is worth handling
                else:
                    entry = [slot, handler, msg]
                    self._pending[slot] = entry
                    self._events.put(entry)

        inp.listen(enqueue)

    def _on_clock(self, handler: Callable[[Clock], None]) -> Input[Clock]:
        """The tick trigger: the bus clock; also keeps `bus_time` current and starts a new
        clock epoch when the clock goes back."""
        clock: Input[Clock] = self.clock_input or self.subscribe("clock")

        def tick(msg: Clock) -> None:
            if self._clock_stamp is not None and msg.stamp < self._clock_stamp - _STAMP_EPS:
                self._new_epoch(msg)
            if self._first_tick is None:
                self._first_tick = msg.tick
            self._clock_stamp = self.bus_time = msg.stamp
            handler(msg)
            self._ticks += 1
            if self._ticks == JOIN_CLOCKS and self._first_tick != 0:
                self.settled_stamp = msg.stamp

        self._on(clock, tick)
        return clock

    def per_epoch(self, factory: Callable[[], T]) -> PerEpoch[T]:
        """`factory()`, built anew at each new clock epoch: for a core with time-based state."""
        obj = PerEpoch(factory)
        self._per_epoch.append(obj)
        return obj

    def _new_epoch(self, clock: Clock) -> None:
        self.log.info(
            "clock went back from %.3f to %.3f s: a new clock epoch, inputs and cores reset",
            self._clock_stamp,
            clock.stamp,
        )
        self.counters.add("clock_epochs")
        self._first_tick, self._ticks, self.settled_stamp = clock.tick, 0, -math.inf
        for inp in self._inputs:
            inp.forget_after(clock.stamp)
        for obj in self._per_epoch:
            obj.renew()

    def on_shutdown(self, fn: Callable[[], None]) -> None:
        self._shutdown_hooks.append(fn)

    def saw_clock(self) -> None:
        """Count a clock this node published or received (one thread does either)."""
        self._clocks_seen += 1

    @property
    def settling(self) -> bool:
        """This node joined a running chain (its first tick was not the epoch's first) and has
        handled fewer than `JOIN_CLOCKS` ticks: the samples these ticks list may have been
        published before its subscriptions reached their publishers, so it waits for none."""
        return self._first_tick not in (None, 0) and self._ticks < JOIN_CLOCKS

    def in_chain(self, service: str) -> bool:
        """`service` is alive and either was before this node saw its first clock or has been
        for `JOIN_CLOCKS` clocks since: a lockstep wait may wait for it."""
        joined = self._joined.get(service)
        return joined is not None and self._clocks_seen - joined >= JOIN_CLOCKS

    def _on_alive(self, sample: zenoh.Sample) -> None:
        service = str(sample.key_expr).rsplit("/", 1)[-1]
        if sample.kind == zenoh.SampleKind.PUT:
            self._joined[service] = self._clocks_seen if self._clocks_seen else -math.inf
            self.alive.add(service)
        else:
            self.alive.discard(service)
            self._joined.pop(service, None)
            with self._clock_lock:
                if service in keys.CLOCK_SOURCES:  # the next one (a restarted sim) is followed
                    self._clock_locked = False
                if service in self._command_locks:  # the next commander (a restarted legs)
                    self._command_locks[service].release()

    # --- logging and status ---------------------------------------------------------------

    def log_limited(self, tag: str, text: str, period_s: float = 5.0) -> None:
        """Log a warning at most once per `period_s` per tag."""
        now = time.monotonic()
        if now - self._limited.get(tag, -1e9) >= period_s:
            self._limited[tag] = now
            self.log.warning(text)

    def status(self) -> ServiceStatus:
        # cpu_s and up_s let a log tell what each process cost (hexapod.metrics: cpu_percent).
        details = {
            **self.details,
            "cpu_s": round(time.process_time(), 3),
            "up_s": round(time.monotonic() - self._started, 3),
        }
        return ServiceStatus(
            stamp=time.time(),
            service=self.name,
            pid=os.getpid(),
            state=self.state,
            bus_time=self.bus_time,
            counters=self.counters.snapshot(),
            details=details,
        )

    def _status_loop(self) -> None:
        alive = time.monotonic()
        while not self._stop.wait(
            STARTUP_STATUS_PERIOD_S if time.monotonic() - alive < STARTUP_S else STATUS_PERIOD_S
        ):
            if self.bus.orphaned():
                self.log.warning("supervisor gone: stopping")
                self.stop()
                return
            try:
                self.publish_status()
            except zenoh.ZError:
                return

    def publish_status(self) -> None:
        """Publish the status now (a state change), besides every STATUS_PERIOD_S."""
        self._status_pub.put(self.status().encode())

    # --- main loop ------------------------------------------------------------------------

    def stop(self) -> None:
        self._stop.set()
        self._events.put(None)

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def run(self) -> None:
        """Handle trigger events until stopped; a service with a `step` (a clock source)
        has it called in a loop instead, doing its own waiting."""
        step = self._step
        self._claim_clock()
        # Alive only once built: a peer that waits for us then finds our subscribers declared.
        self._token = self.session.liveliness().declare_token(keys.alive_key(self.name, self.robot))
        threading.Thread(target=self._status_loop, name="status", daemon=True).start()
        if self.state == "starting":
            self.state = "running"
        try:
            while not self._stop.is_set():
                if step is not None:
                    self.publish(step())
                    continue
                try:
                    event = self._events.get(timeout=0.1)
                except queue.Empty:
                    continue
                if event is None:
                    continue
                with self._pending_lock:  # taken: a newer message of its slot queues anew
                    if self._pending.get(event[0]) is event:
                        del self._pending[event[0]]
                    msg = event[2]
                event[1](msg)
        finally:
            # The last word, after the last tick: a periodic status may be up to
            # STATUS_PERIOD_S older, and a run's summary reads the last one.
            with contextlib.suppress(zenoh.ZError):
                self.publish_status()
            self.close()

    def _claim_clock(self) -> None:
        """One clock source per robot, enforced: a sim or gateway that finds another alive for
        its robot (a second `hexapod up`, `COMPOSE_PROFILES=hw,sim`) refuses to run, one line and
        exit 2 (the supervisor leaves it down). Two that start in the same instant both run;
        every node then follows the first clock it hears (`foreign_clock`)."""
        if self.name not in keys.CLOCK_SOURCES:
            return
        # `alive` holds the tokens heard since the node opened (built: a while ago).
        others = sorted(
            (self.alive & set(keys.CLOCK_SOURCES))
            | set(clock_sources_alive(self.session, self.robot))
        )
        if others:
            raise ServiceFailure(
                f"a clock source of robot {self.robot} is alive on this bus already "
                f"({', '.join(others)}): one clock per robot; stop it, or run this one under "
                "another robot id ($HEXAPOD_ROBOT) or hub port ($HEXAPOD_ZENOH_PORT)",
                EXIT_INPUT_ERROR,
            )

    def close(self) -> None:
        """Run the shutdown hooks once and close the session, even when a hook fails (the
        first failure is raised after the session is closed)."""
        self._stop.set()
        hooks, self._shutdown_hooks = self._shutdown_hooks, []
        failure: Exception | None = None
        for fn in hooks:
            try:
                fn()
            except Exception as exc:  # re-raised below, once the session is closed
                failure = failure or exc
        with self._close_lock:  # the run loop's end and its owner may close at once
            token, self._token = self._token, None
            try:
                if token is not None:
                    token.undeclare()
                self.session.close()
            except zenoh.ZError:
                pass
        if failure is not None:
            raise failure


def install_signal_handlers(node: Node) -> None:
    def handler(signum: int, _frame: Any) -> None:
        node.log.info("signal %s: stopping", signal.Signals(signum).name)
        node.stop()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


def add_config_args(p: argparse.ArgumentParser, set_help: str) -> None:
    """--config (default $HEXAPOD_CONFIG, read here at the entry point) and --set."""
    p.add_argument(
        "--config",
        default=os.environ.get("HEXAPOD_CONFIG"),
        help="robot config YAML (default $HEXAPOD_CONFIG, else config/robot.yaml)",
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=set_help)


def base_parser(name: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python -m services.{name}", description=description)
    add_config_args(p, "override a config key, e.g. --set gait.step_size_m=0.08 (repeatable)")
    p.add_argument(
        "--robot", help="robot id in the key space (default: config name or $HEXAPOD_ROBOT)"
    )
    p.add_argument(
        "--zenoh-config", help="Zenoh config file (default: loopback peer; $ZENOH_CONFIG)"
    )
    p.add_argument(
        "--log-level",
        default=os.environ.get("HEXAPOD_LOG", "INFO"),
        help="logging level (default INFO)",
    )
    return p


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """`--set KEY=VALUE` items -> {KEY: value}, each VALUE read as (safe) YAML."""
    out = {}
    for item in items:
        k, sep, v = item.partition("=")
        if not sep or not k:
            raise ConfigError(f"--set {short_repr(item, 60)}: expected KEY=VALUE")
        try:
            out[k] = load_yaml(v, f"--set {key_name(k, 60)}")
        except YamlError as exc:
            raise ConfigError(str(exc)) from None
    return out


class ServiceFailure(RuntimeError):
    """A failure a service reports in one line and exits with `code` (1 at run time, 2 for a
    bad argument such as an output path it cannot create), without a traceback."""

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code


# What a service reports as a usage, config or input-file error: one line, exit 2.
INPUT_ERRORS = (ConfigError, ScenarioError, YamlError, keys.RobotIdError)
EXIT_INPUT_ERROR = 2  # usage, config or input-file error (contract with hexapod up/run)
EXIT_RUNTIME_ERROR = 1


def _open_node(name: str, cfg: RobotConfig, bus: BusOptions) -> Node | int:
    """The service's node, or the exit code after a one-line error."""
    try:
        return Node(name, cfg, bus)
    except keys.RobotIdError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    except zenoh.ZError as exc:
        zenoh_file = bus.zenoh_config
        where = zenoh_file or "default config"
        print(f"{name}: cannot open the bus ({where}): {one_line(str(exc))}", file=sys.stderr)
        return EXIT_INPUT_ERROR if zenoh_file else EXIT_RUNTIME_ERROR


def service_main(
    name: str,
    description: str,
    build: Callable[[Node, argparse.Namespace], Service],
    add_args: Callable[[argparse.ArgumentParser], None] | None = None,
    argv: list[str] | None = None,
) -> int:
    """Entry point of a service: parse args, load config, open the node, `build` its
    `Service` (declaring inputs on the node), serve it, run.
    A config, scenario or robot id error (in the files or in `build`) is one line and exit 2."""
    parser = base_parser(name, description)
    if add_args:
        add_args(parser)
    args = parser.parse_args(argv)
    try:
        logging.basicConfig(
            level=args.log_level.upper(), format=f"%(asctime)s {name} %(levelname)s %(message)s"
        )
    except ValueError:
        print(f"{name}: unknown log level {short_repr(args.log_level)}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    try:
        cfg = load_config(args.config, parse_overrides(args.set))
    except ConfigError as exc:
        print(f"{name}: config error: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    try:
        env = BusOptions.from_env()
    except ConfigError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    bus = dataclasses.replace(
        env, robot=args.robot or env.robot, zenoh_config=args.zenoh_config or env.zenoh_config
    )
    node = _open_node(name, cfg, bus)
    if isinstance(node, int):
        return node
    install_signal_handlers(node)
    try:
        try:
            node.serve(build(node, args))
        except INPUT_ERRORS as exc:  # the service's own files (a scenario) or arguments
            print(f"{name}: {exc}", file=sys.stderr)
            node.close()
            return EXIT_INPUT_ERROR
        node.run()
    except ServiceFailure as exc:
        node.close()
        print(f"{name}: {exc}", file=sys.stderr)
        return exc.code
    except Exception:
        node.log.exception("fatal error")
        node.close()
        return EXIT_RUNTIME_ERROR
    return 0
