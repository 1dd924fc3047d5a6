"""Bus fuzz: `hexapod up` (sim, every controller, recorder) on a private hub port and robot id,
generated payloads on every key of the key table, then what held:

- no service died or restarted (status pids, the supervisor's report);
- every joint command legs published decoded, finite and within the joint limits;
- the robot walked on: the true body moved on after the fuzz (WALK_ON_M) and did not fall
  (`hexapod.metrics`: the body touched the ground or tipped over); its lowest height is shown;
- how many payloads each service refused (`decode_errors`), found in the future
  (`future_stamps`), and how many joint targets the sim clipped (`clipped_targets`: valid
  commands from the fuzzer itself, which the sim obeys within the limits; issue 12 adds
  command ownership).

The payloads (tests/message_gen.py): random bytes, random msgpack, the right field names with
random values, valid messages with one field broken, valid messages of any type with values
anywhere in their ranges. The fuzzer's own samples carry no attachment, every service's do
(`shared.runtime.SEQUENCE`): that tells the robot's traffic from the fuzzer's.

    python -m tests.fuzz_bus --payloads 100000      # make fuzz
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from hexapod.metrics import FALL_TILT_DEG
from shared import keys
from shared import messages as m
from shared.config import RobotConfig
from shared.geometry import joint_limits
from shared.runtime import SEQUENCE, STATUS_PERIOD_S, BusOptions, zenoh_config
from tests.conftest import free_port, wait_until
from tests.message_gen import junk

ROOT = Path(__file__).resolve().parent.parent
WALK_ON_M = 0.05  # m the body must move within 20 s after the fuzz
LIMIT_TOL_RAD = 1e-9
SERVICES = ("sim", "guidance", "tilt", "planner", "legs", "height", "recorder")


def fuzz_keys(robot: str) -> list[tuple[str, type[m.Message]]]:
    """Every key of the table, `status/*` as one status key of a service that is not there."""
    return [
        (keys.key(s, robot) if "*" not in s else keys.status_key("fuzz", robot), spec.message)
        for s, spec in keys.KEYS.items()
    ]


@dataclass
class Watch:
    """The fuzz's view of the robot's own traffic (samples with a sequence attachment)."""

    cfg: RobotConfig
    pids: dict[str, set[int]] = field(default_factory=dict)
    counters: dict[str, dict[str, int]] = field(default_factory=dict)
    commands: int = 0
    bad_commands: list[str] = field(default_factory=list)
    position: np.ndarray | None = None
    lowest_z: float = np.inf
    fell: bool = False  # as hexapod.metrics has it: the body touched down or tipped over

    def attach(self, session: zenoh.Session, robot: str) -> list[object]:
        self._lo, self._hi = joint_limits(self.cfg)
        return [
            session.declare_subscriber(keys.status_key("*", robot), self._status),
            session.declare_subscriber(keys.key("truth/state", robot), self._truth),
            session.declare_subscriber(keys.key("cmd/joints", robot), self._command),
        ]

    @staticmethod
    def ours(sample: zenoh.Sample) -> bool:
        a = sample.attachment
        return a is not None and len(a.to_bytes()) == SEQUENCE.size

    def _status(self, sample: zenoh.Sample) -> None:
        try:  # the status publisher attaches nothing: the fuzzer's junk is told by decoding
            st = m.decode(m.ServiceStatus, sample.payload.to_bytes())
        except m.DecodeError:
            return
        if st.service in SERVICES and str(sample.key_expr).endswith(f"/{st.service}"):
            self.pids.setdefault(st.service, set()).add(st.pid)
            self.counters[st.service] = st.counters

    def _truth(self, sample: zenoh.Sample) -> None:
        if self.ours(sample):
            state = m.decode(m.TruthState, sample.payload.to_bytes())
            self.position = state.position
            self.lowest_z = min(self.lowest_z, float(state.position[2]))
            tilted = np.any(np.abs(np.degrees(state.rpy[:2])) > FALL_TILT_DEG)
            self.fell = self.fell or state.body_ground_contact or bool(tilted)

    def _command(self, sample: zenoh.Sample) -> None:
        if not self.ours(sample):
            return
        self.commands += 1
        try:
            q = m.decode(m.JointCommand, sample.payload.to_bytes()).position
        except m.DecodeError as exc:
            self.bad_commands.append(str(exc))
            return
        if not (np.all(q >= self._lo - LIMIT_TOL_RAD) and np.all(q <= self._hi + LIMIT_TOL_RAD)):
            self.bad_commands.append(f"out of the limits: {np.round(q, 3).tolist()}")

    def total(self, name: str) -> dict[str, int]:
        return {s: c.get(name, 0) for s, c in sorted(self.counters.items())}


def throw(
    session: zenoh.Session, robot: str, count: int, seed: int, rate_hz: float
) -> dict[str, int]:
    """Put `count` generated payloads, keys chosen at random, at most `rate_hz` a second.
    Returns how many went to each key."""
    rng = np.random.default_rng(seed)
    targets = fuzz_keys(robot)
    pubs = [session.declare_publisher(k) for k, _ in targets]
    sent = dict.fromkeys((k for k, _ in targets), 0)
    t0 = time.monotonic()
    for n in range(count):
        i = int(rng.integers(len(targets)))
        key, cls = targets[i]
        pubs[i].put(junk(cls, rng))
        sent[key] += 1
        ahead = t0 + (n + 1) / rate_hz - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
    return sent


@dataclass(frozen=True)
class Result:
    payloads: int
    deaths: list[str]  # supervisor lines that report a death or restart
    restarted: list[str]  # services seen with more than one pid
    commands: int
    bad_commands: list[str]
    moved_m: float  # during the fuzz
    walks_on: bool  # moved WALK_ON_M more after it
    lowest_z_m: float
    fell: bool
    decode_errors: dict[str, int]
    future_stamps: dict[str, int]
    clipped_targets: int

    def ok(self) -> bool:
        return (
            not self.deaths
            and not self.restarted
            and self.commands > 0
            and not self.bad_commands
            and self.walks_on
            and not self.fell
        )

    def lines(self) -> list[str]:
        return [
            f"payloads thrown: {self.payloads}",
            f"service deaths/restarts: {len(self.deaths)} {self.deaths[:3]} {self.restarted}",
            f"joint commands from legs: {self.commands}, NaN or out of the limits: "
            f"{len(self.bad_commands)} {self.bad_commands[:3]}",
            f"robot: moved {self.moved_m:.3f} m during the fuzz, walks on after: {self.walks_on}, "
            f"lowest body z {self.lowest_z_m:.3f} m, fell: {self.fell}",
            f"decode_errors: {self.decode_errors} (total {sum(self.decode_errors.values())})",
            f"future_stamps: {self.future_stamps} (total {sum(self.future_stamps.values())})",
            f"sim clipped_targets (fuzzer's own valid commands): {self.clipped_targets}",
        ]


def fuzz_up(
    payloads: int, seed: int, rate_hz: float, workdir: Path, log: Path | None = None
) -> Result:
    """Start `hexapod up`, throw the payloads once every service is up and walking, settle,
    stop everything and tell what held; `log` keeps what the services wrote to stderr."""
    robot, record = f"fuzz{os.getpid()}", workdir / "fuzz.mcap"
    env = dict(os.environ, HEXAPOD_ZENOH_PORT=str(free_port()), HEXAPOD_ROBOT=robot)
    os.environ.update({k: env[k] for k in ("HEXAPOD_ZENOH_PORT", "HEXAPOD_ROBOT")})
    up = subprocess.Popen(
        [sys.executable, "-m", "hexapod", "up", "--without", "viz", "--record", str(record)],
        cwd=ROOT,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    report: list[str] = []
    reader = threading.Thread(target=lambda: report.extend(up.stderr), daemon=True)
    reader.start()
    cfg = RobotConfig()
    watch = Watch(cfg)
    session = zenoh.open(zenoh_config("peer", BusOptions.from_env()))
    subs = watch.attach(session, robot)
    try:
        if not wait_until(
            lambda: set(SERVICES) <= set(watch.pids) and watch.position is not None, 90
        ):
            raise RuntimeError(f"services not up: {sorted(watch.pids)}; {''.join(report)[-500:]}")
        started = watch.position.copy()
        if not wait_until(lambda: np.linalg.norm(watch.position[:2] - started[:2]) > 0.02, 30):
            raise RuntimeError("the robot does not walk before the fuzz")
        watch.lowest_z, watch.fell = np.inf, False
        before = watch.position.copy()
        throw(session, robot, payloads, seed, rate_hz)
        moved = float(np.linalg.norm(watch.position[:2] - before[:2]))
        after = watch.position.copy()
        walks_on = wait_until(
            lambda: np.linalg.norm(watch.position[:2] - after[:2]) > WALK_ON_M, 20
        )
        time.sleep(2.0 * STATUS_PERIOD_S)  # the last status counters
    finally:
        for s in subs:
            s.undeclare()  # type: ignore[attr-defined]
        session.close()
        up.send_signal(signal.SIGINT)
        up.wait(60)
        reader.join(5)
    if log is not None:
        log.write_text("".join(report))
    deaths = [ln.strip() for ln in report if " died " in ln or "restarted " in ln]
    return Result(
        payloads=payloads,
        deaths=deaths,
        restarted=sorted(s for s, p in watch.pids.items() if len(p) > 1),
        commands=watch.commands,
        bad_commands=watch.bad_commands,
        moved_m=moved,
        walks_on=walks_on,
        lowest_z_m=watch.lowest_z,
        fell=watch.fell,
        decode_errors=watch.total("decode_errors"),
        future_stamps=watch.total("future_stamps"),
        clipped_targets=watch.total("clipped_targets").get("sim", 0),
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m tests.fuzz_bus",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--payloads", type=int, default=100_000, help="how many (default 100000)")
    p.add_argument("--seed", type=int, default=1, help="generator seed (default 1)")
    p.add_argument(
        "--rate", type=float, default=2000.0, help="payloads per second at most (default 2000)"
    )
    p.add_argument("--log", type=Path, help="write the services' stderr to this file")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="hexapod-fuzz-") as tmp:
        result = fuzz_up(args.payloads, args.seed, args.rate, Path(tmp), args.log)
    for line in result.lines():
        print(line)
    print("fuzz: " + ("held" if result.ok() else "FAILED"))
    return 0 if result.ok() else 1


if __name__ == "__main__":
    sys.exit(main())
