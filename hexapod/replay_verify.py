"""`hexapod replay FILE --verify SERVICE ...`: re-run services against a recorded run and
compare their outputs with the recorded ones.

The services start fresh on a private bus (their own hub port, a unique robot id, no Zenoh
config file), with the recorded run config (written as their run config file) and scenario
(the log's metadata) and the same arguments `hexapod up` gives them. Their inputs, as
`shared.keys.KEYS` lists them (the clock among them), are fed from the log tick by tick in
recorded order: a tick's inputs, then a wait for the services' outputs of that tick (they
carry the clock stamp) before the next. The verifier holds the liveliness tokens of the input
publishers that ran in the recording (those with a status), so lockstep waits behave as they
did. These samples carry no replay attachment: the private bus has no actuator, and the
services under test must take them (legs declares its
inputs actuating).

Each output is compared with the recorded output of the same key and stamp: numbers and float
arrays by their largest absolute difference, anything else by equality. A service that only
answers some ticks (height) is not waited for on the others.
"""

from __future__ import annotations

import bisect
import collections
import contextlib
import dataclasses
import math
import os
import shutil
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from hexapod.launch import (
    ServiceOptions,
    common_args,
    free_port,
    peer_config,
    private_env,
    service_args,
    write_config,
)
from hexapod.playback import declare_publishers
from hexapod.supervisor import HARDWARE_SERVICES, SERVICES, Supervisor
from shared import keys
from shared.config import ConfigError, RobotConfig, config_from_text
from shared.mcaplog import (
    META_RUN_CONFIG,
    META_SCENARIO,
    Record,
    Recording,
    decode_record,
    suffix_of,
)
from shared.messages import DecodeError, Message, ServiceStatus, decode
from shared.scenario import ScenarioError, scenario_from_text

CLOCK_SOURCES = ("sim", "hw_gateway")
START_TIMEOUT_S = 30.0
TICK_TIMEOUT_S = 3.0
MAX_MISSING_TICKS = 5  # consecutive ticks without an expected output: the services are stuck


def service_io(names: Iterable[str]) -> tuple[set[str], set[str]]:
    """(inputs to feed, outputs to compare) of a set of services, from the key table; what
    one of them publishes for another is compared, not fed."""
    names = set(names)
    outputs = {s for s, spec in keys.KEYS.items() if names & set(spec.publishers)}
    inputs = {s for s, spec in keys.KEYS.items() if names & set(spec.subscribers)} - outputs
    return inputs, outputs


@dataclass
class Tick:
    """One clock tick of the recording: the inputs to feed, the outputs to expect."""

    stamp: int
    inputs: list[Record] = field(default_factory=list)
    outputs: list[Record] = field(default_factory=list)


def plan_ticks(records: Iterable[Record], inputs: set[str], outputs: set[str]) -> list[Tick]:
    """Group the records by tick: a record stamped within the clock's range belongs to the
    first tick at or after its stamp; one stamped otherwise (a wall-stamped mission) to the
    next clock in the log, and is dropped after the last clock."""
    recs = [r for r in records if r.suffix in inputs or r.suffix in outputs]
    clocks = [r.publish_time for r in recs if r.suffix == "clock"]
    if not clocks:
        return []
    ticks = [Tick(stamp) for stamp in clocks]
    next_clock = 0
    for r in recs:
        if clocks[0] <= r.publish_time <= clocks[-1]:
            k = bisect.bisect_left(clocks, r.publish_time)
        elif next_clock < len(clocks):
            k = next_clock
        else:
            continue
        next_clock += r.suffix == "clock"
        (ticks[k].outputs if r.suffix in outputs else ticks[k].inputs).append(r)
    return ticks


def field_difference(a: Any, b: Any) -> float:
    """|a - b| for numbers and float arrays; 0 or inf for anything else (equal or not)."""
    if isinstance(a, np.ndarray):
        if a.shape != b.shape or a.dtype != b.dtype:
            return math.inf
        if a.dtype.kind == "f":
            return float(np.max(np.abs(a - b), initial=0.0))
        return 0.0 if np.array_equal(a, b) else math.inf
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool):
        return abs(a - b)
    return 0.0 if a == b else math.inf


def difference(a: Message, b: Message) -> tuple[float, str]:
    """The largest field difference of two messages of one type, and that field's name."""
    worst, where = 0.0, ""
    for f in dataclasses.fields(a):
        d = field_difference(getattr(a, f.name), getattr(b, f.name))
        if d > worst:
            worst, where = d, f.name
    return worst, where


@dataclass
class KeyResult:
    """What the comparison found for one output key."""

    compared: int = 0
    missing: int = 0
    extra: int = 0
    max_diff: float = 0.0
    field: str = ""
    first_bad_s: float | None = None

    def add(self, recorded: Message, got: Message | None, tolerance: float) -> None:
        if got is None:
            self.missing += 1
            return
        self.compared += 1
        d, where = difference(recorded, got)
        if d > self.max_diff:
            self.max_diff, self.field = d, where
        if d > tolerance and self.first_bad_s is None:
            self.first_bad_s = recorded.stamp

    def failed(self, tolerance: float) -> bool:
        return bool(self.missing or self.extra or self.max_diff > tolerance)


def format_results(results: dict[str, KeyResult], tolerance: float) -> str:
    lines = [f"{'key':<22}{'compared':>9}{'missing':>9}{'extra':>7}  {'max diff':<10} field"]
    for suffix, r in sorted(results.items()):
        where = f"{r.field}" + (f" (first at {r.first_bad_s:.3f} s)" if r.first_bad_s else "")
        lines.append(
            f"{suffix:<22}{r.compared:>9}{r.missing:>9}{r.extra:>7}  {r.max_diff:<10.3g} "
            f"{where or '-'}" + ("  FAIL" if r.failed(tolerance) else "")
        )
    return "\n".join(lines)


class Outputs:
    """The services' outputs as they arrive, by (key suffix, stamp in ns)."""

    def __init__(self) -> None:
        self._got: dict[tuple[str, int], collections.deque[Message]] = collections.defaultdict(
            collections.deque
        )
        self._cond = threading.Condition()
        self.undecodable = 0

    def callback(self, suffix: str) -> Callable[[zenoh.Sample], None]:
        spec = keys.KEYS[suffix]

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                msg = decode(spec.message, sample.payload.to_bytes())
            except DecodeError:
                self.undecodable += 1
                return
            with self._cond:
                self._got[(suffix, round(msg.stamp * 1e9))].append(msg)
                self._cond.notify_all()

        return on_sample

    def take(self, suffix: str, stamp: int, deadline: float) -> Message | None:
        """The first output of that key and stamp, waiting until `deadline` (monotonic)."""
        with self._cond:
            while not self._got.get((suffix, stamp)):
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            return self._got[(suffix, stamp)].popleft()

    def leftovers(self) -> collections.Counter[str]:
        with self._cond:
            return collections.Counter({k[0]: len(q) for k, q in self._got.items() if q})


@dataclass(frozen=True)
class RecordedInputs:
    """The run config and scenario of a log's metadata, checked (None: not recorded)."""

    config: RobotConfig | None
    scenario_yaml: str | None


def recorded_inputs(metadata: dict[str, dict[str, str]]) -> RecordedInputs:
    """The log's run config and scenario text, checked as untrusted input through the same
    loaders as the files (a ConfigError or ScenarioError if either is invalid)."""
    config_yaml = metadata.get(META_RUN_CONFIG, {}).get("config_yaml") or None
    config = config_from_text(config_yaml, "the log's run config") if config_yaml else None
    scenario_yaml = metadata.get(META_SCENARIO, {}).get("yaml") or None
    if scenario_yaml is not None:
        scenario_from_text(scenario_yaml, "the log's scenario")
    return RecordedInputs(config, scenario_yaml)


class PrivateBus:
    """A hub and the services under test on a private port and robot id, with the log's
    config and scenario; the verifier's own session on it."""

    def __init__(self, names: list[str], recorded: RecordedInputs) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="hexapod-verify-"))  # private: mode 0700
        self.robot = f"verify{uuid.uuid4().hex[:8]}"
        self.port = free_port()
        common = common_args(self._config_file(recorded.config), self.robot)
        scenario = self._scenario_file(recorded.scenario_yaml)
        env = private_env(os.environ, self.port)  # never the live bus, never another config
        self.sup = Supervisor(env=env, log_dir=self.dir / "logs")
        self.sup.add("router", restart=False)
        options = ServiceOptions(scenario, record=None, duration=0.0, realtime=False, gui=False)
        for name in names:
            self.sup.add(name, service_args(name, common, options, []), restart=False)
        self.session: zenoh.Session | None = None
        self.publishers: dict[str, zenoh.Publisher] = {}
        self.handles: list[Any] = []  # stand-in tokens and output subscribers

    def _config_file(self, config: RobotConfig | None) -> Path | None:
        if config is None:
            print("hexapod replay: the log has no run config; using the default", file=sys.stderr)
            return None
        return write_config(self.dir, config)

    def _scenario_file(self, scenario_yaml: str | None) -> str | None:
        if scenario_yaml is None:
            return None
        path = self.dir / "scenario.yaml"  # a fixed name: never one taken from the log
        path.write_text(scenario_yaml)
        return str(path)

    def start(
        self, stand_ins: set[str], feeds: dict[str, str], outputs: Outputs, wanted: set[str]
    ) -> None:
        """Start the hub and the services; hold the liveliness tokens of `stand_ins`, declare
        publishers for the `feeds` channels (topic -> encoding), take the `wanted` outputs
        into `outputs`; return once every service is up and linked."""
        names = {c.name for c in self.sup.children} - {"router"}
        self.sup.start_all()
        self.session = zenoh.open(peer_config(self.port))
        seen: set[str] = set()

        def on_status(sample: zenoh.Sample) -> None:
            with contextlib.suppress(DecodeError):
                seen.add(decode(ServiceStatus, sample.payload.to_bytes()).service)

        status_sub = self.session.declare_subscriber(keys.status_key("*", self.robot), on_status)
        for publisher in stand_ins:
            token = self.session.liveliness().declare_token(keys.alive_key(publisher, self.robot))
            self.handles.append(token)
        for s in wanted:
            sub = self.session.declare_subscriber(keys.key(s, self.robot), outputs.callback(s))
            self.handles.append(sub)
        deadline = time.monotonic() + START_TIMEOUT_S
        # A status comes after the service's subscribers; then wait for the direct peer links,
        # since samples of two keys may pass each other while the route moves off the hub.
        while not (names <= seen and len(self.session.info.peers_zid()) >= len(names)):
            self.check_alive()
            if time.monotonic() > deadline:
                missing = sorted(names - seen)
                raise RuntimeError(f"services did not start: {missing}; logs in {self.dir}")
            time.sleep(0.05)
        status_sub.undeclare()
        self.publishers = declare_publishers(self.session, self.robot, feeds, lambda _: True)

    def check_alive(self) -> None:
        for c in self.sup.children:
            if c.proc is not None and c.proc.poll() is not None:
                raise RuntimeError(f"{c.name} exited ({c.proc.returncode}); log in {self.dir}")

    def put(self, rec: Record) -> None:
        self.publishers[rec.topic].put(rec.data)

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
        self.sup.stop_all()


def check_services(names: list[str]) -> str | None:
    """Why these services cannot be verified, or None."""
    known = set(SERVICES) | set(HARDWARE_SERVICES)
    for name in names:
        if name not in known:
            return f"unknown service {name!r} (services: {', '.join(sorted(known))})"
        if name in CLOCK_SOURCES:
            return f"{name} drives the clock and the physics; verify the controllers"
        if not service_io([name])[1]:
            return f"{name} publishes no key of the key table: nothing to compare"
    return None


def verify(
    log: Recording, names: list[str], tolerance: float, on_tick: Callable[[int, int], None]
) -> int:
    """Run the comparison; print the table; 0 if every output matched, 1 if not, 2 if the
    verification could not run."""
    problem = check_services(names)
    if problem:
        print(f"hexapod replay --verify: {problem}", file=sys.stderr)
        return 2
    inputs, wanted = service_io(names)
    ran: set[str] = set()  # the services of the recorded run: those with a status

    def note_services(records: Iterable[Record]) -> Iterable[Record]:
        for r in records:
            if r.suffix.startswith("status/"):
                ran.add(r.suffix.removeprefix("status/"))
            yield r

    ticks = plan_ticks(note_services(log.messages()), inputs, wanted)
    for note in log.notes():
        print(f"hexapod replay --verify: {note}", file=sys.stderr)
    # Stand in for the input publishers that were alive, so lockstep waits are as recorded.
    stand_ins = {p for s in inputs for p in keys.KEYS[s].publishers if p in ran}
    if not ticks:
        print("hexapod replay --verify: the log has no clock", file=sys.stderr)
        return 2
    try:
        recorded = recorded_inputs(log.metadata())
    except (ConfigError, ScenarioError) as exc:
        print(f"hexapod replay --verify: {exc}", file=sys.stderr)
        return 2
    results = {s: KeyResult() for s in sorted(wanted)}
    outputs = Outputs()
    bus = PrivateBus(names, recorded)
    try:
        feeds = {t: e for t, e in log.channels().items() if suffix_of(t) in inputs}
        bus.start(stand_ins, feeds, outputs, wanted)
        missing_run = 0
        for i, tick in enumerate(ticks):
            for rec in tick.inputs:
                bus.put(rec)
            deadline = time.monotonic() + TICK_TIMEOUT_S
            missed = False
            for rec in tick.outputs:
                recorded = decode_record(rec)
                if recorded is None:
                    continue
                got = outputs.take(rec.suffix, rec.publish_time, deadline)
                results[rec.suffix].add(recorded, got, tolerance)
                missed |= got is None
            missing_run = missing_run + 1 if missed else 0
            if missing_run >= MAX_MISSING_TICKS:
                bus.check_alive()
                raise RuntimeError(f"no outputs for {missing_run} ticks; logs in {bus.dir}")
            on_tick(i + 1, len(ticks))
        time.sleep(0.2)  # outputs the recording does not have may still be on their way
        for suffix, n in outputs.leftovers().items():
            results[suffix].extra += n
    except RuntimeError as exc:
        print(f"\nhexapod replay --verify: {exc}", file=sys.stderr)
        return 2  # the services' logs stay in bus.dir
    finally:
        bus.close()
    shutil.rmtree(bus.dir, ignore_errors=True)
    print(f"verify {', '.join(names)} against {log.path}: {len(ticks)} ticks")
    print(format_results(results, tolerance))
    failed = [s for s, r in results.items() if r.failed(tolerance)]
    if failed:
        print(f"FAIL: {', '.join(failed)} differ (tolerance {tolerance:g})")
        return 1
    print(f"OK: every output within {tolerance:g}")
    return 0
