"""The real two-host topology (issue 12): two network namespaces, `robot` and `laptop`, joined
by a veth pair, each with its own `hexapod router`, mutual TLS between them (`hexapod certs`).

On the robot: the hardware gateway over pty-emulated Teensy and hedgehog (the helpers of
test_hw_gateway_integration.py, run by this process), a legs stand-in and a robot-local
operator (tests/two_hosts_agent.py). On the laptop: the recorder, viz, and an agent that observes,
forges and sends operator commands; intruders without a (valid) certificate.

Needs root and `ip netns` (skipped otherwise). Measured figures are printed (`-s`); they are
wall-clock, so noisy on a loaded machine. The second test (the laptop's router killed for
10 s) is the slow one: ~20 s."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import wait_until
from test_hw_gateway_integration import Hedgehog, Pty, Teensy
from two_hosts_agent import FORGED_Q

from services.hw_gateway.servo_link import FrameType, PulseMap
from shared.config import RobotConfig
from shared.mcaplog import LogFile

ROOT = Path(__file__).resolve().parent.parent
CFG = RobotConfig()
PERIOD_S = CFG.control_period_s
ROBOT_IP, LAPTOP_IP = "10.77.0.1", "10.77.0.2"
LINK = f"tls/{ROBOT_IP}:7448"  # the robot router's endpoint for other hosts
ROBOT_KEYS = ("clock", "sensors/imu", "sensors/lps", "sensors/joints", "cmd/joints",
              "control/mode", "status/hw_gateway")  # fmt: skip
FORGED_KEYS = ("cmd/joints", "clock", "height/reply", "control/mode", "sensors/joints")
ROUTER_DOWN_S = 10.0  # s the laptop's router stays killed
RESUME_S = 3.0  # s: recording resumes within this of the router's return
pytestmark = [pytest.mark.integration, pytest.mark.wall_clock]


def _why_not() -> str | None:
    """Why this machine cannot run the test, or None."""
    if os.geteuid() != 0:
        return "needs root (network namespaces)"
    if shutil.which("ip") is None:
        return "needs iproute2 (`ip netns`)"
    probe = f"hxprobe{os.getpid()}"
    done = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if done.returncode != 0:
        return f"`ip netns add` failed: {done.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], check=False)
    return None


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True)


@dataclass
class Host:
    """One namespace and the processes started in it."""

    ns: str
    env: dict[str, str]
    logs: Path
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)

    def start(self, name: str, *cmd: str, stdin: bool = False) -> subprocess.Popen:
        if name in self.procs:  # left by a test that failed: else it would outlive the topology
            self.stop(name, signal.SIGKILL)
        p = subprocess.Popen(
            ["ip", "netns", "exec", self.ns, sys.executable, *cmd],
            cwd=ROOT,
            env=self.env,
            stdin=subprocess.PIPE if stdin else None,
            stdout=subprocess.PIPE if stdin else (self.logs / f"{self.ns}-{name}.log").open("w"),
            stderr=(self.logs / f"{self.ns}-{name}.err").open("w"),
            text=True,
        )
        self.procs[name] = p
        return p

    def router(self, certs: Path, *flags: str) -> subprocess.Popen:
        return self.start("router", "-m", "hexapod", "router", "--certs", str(certs), *flags)

    def agent(self, name: str, *flags: str) -> Agent:
        p = self.start(name, "tests/two_hosts_agent.py", "--robot", self.env["HEXAPOD_ROBOT"],
                       *flags, stdin=True)  # fmt: skip
        return Agent(p)

    def stop(self, name: str, sig: int = signal.SIGTERM) -> None:
        p = self.procs.pop(name)
        if p.poll() is None:
            p.send_signal(sig)
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def stop_all(self) -> None:
        for name in list(self.procs):
            self.stop(name, signal.SIGKILL)


class Agent:
    """Drives tests/two_hosts_agent.py: one command, one JSON reply."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc = proc
        line = proc.stdout.readline()
        assert line, "the agent did not start"

    def ask(self, command: str) -> dict[str, Any]:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def counts(self, since: float = 0.0) -> dict[str, int]:
        return self.ask(f"counts {since!r}")["counts"]

    def status(self) -> dict[str, Any]:
        return self.ask("status")["status"]


@dataclass
class Topology:
    robot: Host
    laptop: Host
    certs: Path
    teensy: Teensy
    observer: Agent  # on the robot: legs stand-in, local operator, observer
    remote: Agent  # on the laptop: observer, forger, operator


def _certs(tmp: Path) -> Path:
    """`hexapod certs`, then each host's share as a deployment copies it; and a foreign CA."""
    made = tmp / "made"
    for out, args in (
        (made, ["--robot-host", f"robot,{ROBOT_IP}", "--laptop", "laptop"]),
        (tmp / "foreign", ["--laptop", "laptop"]),
    ):
        subprocess.run([sys.executable, "-m", "hexapod", "certs", "--out", str(out), *args],
                       cwd=ROOT, check=True, capture_output=True)  # fmt: skip
    for host, extra in (("robot", ["laptops.txt"]), ("laptop", [])):
        share = tmp / host
        share.mkdir()
        for name in ["ca.pem", f"{host}.pem", f"{host}-key.pem", *extra]:
            shutil.copy2(made / name, share / name)
    return tmp


def _namespaces(tag: str) -> tuple[str, str]:
    robot, laptop = f"hxr{tag}", f"hxl{tag}"
    ip("netns", "add", robot)
    ip("netns", "add", laptop)
    ip("link", "add", robot, "type", "veth", "peer", "name", laptop)
    for ns, addr in ((robot, ROBOT_IP), (laptop, LAPTOP_IP)):
        ip("link", "set", ns, "netns", ns)
        ip("-n", ns, "addr", "add", f"{addr}/24", "dev", ns)
        ip("-n", ns, "link", "set", ns, "up")
        ip("-n", ns, "link", "set", "lo", "up")
    return robot, laptop


@pytest.fixture(scope="module")
def topo(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Topology]:
    reason = _why_not()
    if reason:
        pytest.skip(reason)
    tmp = tmp_path_factory.mktemp("two_hosts")
    certs = _certs(tmp)
    env = dict(os.environ, HEXAPOD_ROBOT="hx1", PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT))
    env.pop("HEXAPOD_ZENOH_PORT", None)  # each namespace has its own loopback: the default hub
    env.pop("ZENOH_CONFIG", None)
    tag = str(os.getpid())
    lps, servo = Pty(), Pty()
    hedgehog, teensy = Hedgehog(lps), Teensy(servo)
    robot = laptop = None
    try:
        robot_ns, laptop_ns = _namespaces(tag)
        robot, laptop = Host(robot_ns, env, tmp), Host(laptop_ns, env, tmp)
        hedgehog.start()
        teensy.start()
        robot.router(certs / "robot", "--listen", LINK)
        laptop.router(certs / "laptop", "--connect", LINK)
        robot.start("gateway", "-m", "services.hw_gateway", "--servo-port", servo.path,
                    "--lps-port", lps.path, "--no-camera")  # fmt: skip
        observer, remote = robot.agent("observer"), laptop.agent("remote")
        observer.ask("legs")
        yield Topology(robot, laptop, certs, teensy, observer, remote)
    finally:
        for host in (laptop, robot):
            if host is not None:
                host.stop_all()
        for t in (hedgehog, teensy):
            t.stop.set()
            t.join(2)
        lps.close()
        servo.close()
        for ns in (f"hxr{tag}", f"hxl{tag}"):
            subprocess.run(["ip", "netns", "del", ns], check=False, capture_output=True)
        for log in sorted(tmp.glob("*.err")):
            text = log.read_text().strip()
            if text:
                print(f"--- {log.name}\n{text[-3000:]}")


def arming(agent: Agent) -> str:
    return str(agent.status().get("details", {}).get("arming", ""))


def arm(topo: Topology) -> float:
    """The robot-local operator arms; returns when the servo link follows legs (monotonic)."""
    t = time.monotonic()
    topo.observer.ask("order arm")
    assert wait_until(lambda: len(topo.teensy.pulses_since(t)) >= 5, 10.0), arming(topo.observer)
    return t


def forged_frames(teensy: Teensy, since: float) -> int:
    forged = PulseMap(CFG).pulses(np.full(18, FORGED_Q))
    return sum(np.array_equal(p, forged) for p in teensy.pulses_since(since))


def skipped_ticks(agent: Agent) -> int:
    return int(agent.status().get("counters", {}).get("clock_skipped_ticks", 0))


def percentiles(delays: list[float]) -> tuple[float, float]:
    p50, p99 = np.percentile(np.array(delays) * 1000, [50, 99])
    return float(p50), float(p99)


def test_mtls_link_rates_latency_and_refusals(topo: Topology, tmp_path: Path) -> None:
    out = tmp_path / "laptop.mcap"
    topo.laptop.start("recorder", "-m", "services.recorder", "--out", str(out), "--flush-s", "0.1")
    topo.laptop.start("viz", "-m", "services.viz")
    assert wait_until(lambda: topo.observer.counts().get("clock", 0) > 10, 20.0), "no clock"
    assert wait_until(lambda: topo.remote.counts().get("clock", 0) > 10, 10.0), "no clock on laptop"
    arm(topo)

    # Every key of the robot reaches the laptop at the robot's rate.
    t0 = time.time() + 0.5
    time.sleep(3.5)
    t1 = time.time()
    here, there = topo.observer.ask("dump"), topo.remote.ask("dump")
    for k in ROBOT_KEYS:
        n_robot = sum(t0 <= t < t1 for t in here["times"].get(k, []))
        n_laptop = sum(t0 <= t < t1 for t in there["times"].get(k, []))
        print(f"{k}: robot {n_robot}, laptop {n_laptop} in {t1 - t0:.1f} s")
        assert n_robot > 0 and n_laptop >= 0.95 * n_robot - 2, k

    # Added latency: the clock's one-way delay on the laptop minus on the robot.
    robot_p, laptop_p = percentiles(here["delays"][-150:]), percentiles(there["delays"][-150:])
    print(f"clock delay on the robot p50/p99 {robot_p[0]:.2f}/{robot_p[1]:.2f} ms, on the laptop "
          f"{laptop_p[0]:.2f}/{laptop_p[1]:.2f} ms: added p50 {laptop_p[0] - robot_p[0]:.2f} ms, "
          f"p99 {laptop_p[1] - robot_p[1]:.2f} ms")  # fmt: skip
    assert laptop_p[0] - robot_p[0] < 20.0  # ms: two router hops, not a queue

    # Hosts without a valid certificate are refused: no data either way.
    foreign = topo.certs / "foreign"
    intruders = {
        "plain tcp to the tls port": ["--connect", f"tcp/{ROBOT_IP}:7448"],
        "the hub from outside": ["--connect", f"tcp/{ROBOT_IP}:7447"],
        "tls without a certificate": ["--connect", LINK, "--ca", str(topo.certs / "laptop/ca.pem")],
        "a certificate of another CA": [
            "--connect", LINK, "--ca", str(topo.certs / "laptop/ca.pem"),
            "--cert", str(foreign / "laptop.pem"), "--key", str(foreign / "laptop-key.pem"),
        ],
    }  # fmt: skip
    t_forge = time.monotonic()
    for name, flags in intruders.items():
        agent = topo.laptop.agent(name.replace(" ", "-"), *flags)
        assert agent.ask("forge 0.5")["rounds"] > 10
        time.sleep(0.3)
        got = agent.ask("dump")["times"]
        topo.laptop.stop(name.replace(" ", "-"))
        print(f"{name}: received {sum(map(len, got.values()))}")
        assert got == {}, name

    # A certified laptop forges what only robot services publish: none of it reaches the robot.
    assert topo.remote.ask("forge 1.0")["rounds"] > 20
    time.sleep(0.3)
    reached, n_forged = topo.observer.ask("dump")["forged"], forged_frames(topo.teensy, t_forge)
    print(f"forged samples that reached the robot: {reached}; on the servo link: {n_forged}")
    assert topo.remote.ask("dump")["forged"].keys() >= set(FORGED_KEYS)  # it did publish
    assert reached == {} and n_forged == 0
    assert len(topo.teensy.pulses_since(t_forge)) > 50  # following legs all along

    # Its e-stop does reach the robot: the gateway latches and holds.
    t_estop = time.monotonic()
    topo.remote.ask("order estop")
    assert wait_until(lambda: arming(topo.observer).startswith("estop"), 3.0)
    time.sleep(0.3)
    held = topo.teensy.pulses_since(t_estop + 0.2)
    assert held and all(np.array_equal(p, held[0]) for p in held)

    # The recording on the laptop: every robot key, at the robot's rate, and the laptop's viz;
    # nothing the laptop's services publish reaches the robot.
    topo.laptop.stop("viz")
    topo.laptop.stop("recorder")
    arrivals: dict[str, list[int]] = {}
    for rec in LogFile(out).messages():
        arrivals.setdefault(rec.suffix, []).append(rec.log_time)
    robot_times = topo.observer.ask("dump")["times"]
    for k in ROBOT_KEYS:
        window = [t for t in robot_times[k] if t0 <= t < t1]
        recorded = [t for t in arrivals.get(k, []) if t0 * 1e9 <= t < t1 * 1e9]
        assert len(recorded) >= 0.95 * len(window) - 2, (k, len(recorded), len(window))
    viz = sorted(k for k in arrivals if k.startswith("viz/"))
    print(f"recorded on the laptop: {len(arrivals)} keys, viz: {', '.join(viz)}")
    assert viz and "status/viz" in arrivals
    assert not [
        k for k in robot_times if k.startswith("viz/") or k in ("status/viz", "status/recorder")
    ]


def test_laptop_router_killed_robot_walks_on(topo: Topology, tmp_path: Path) -> None:
    """Slow (~20 s): the laptop's router is killed for ROUTER_DOWN_S and started again."""
    out = tmp_path / "laptop.mcap"
    topo.laptop.start("recorder", "-m", "services.recorder", "--out", str(out), "--flush-s", "0.1")
    arm(topo)
    assert wait_until(lambda: topo.remote.counts(time.time() - 0.5).get("clock", 0) > 5, 10.0)
    time.sleep(1.0)  # the recorder has joined

    skipped = skipped_ticks(topo.observer)
    t_kill = time.monotonic()
    topo.laptop.stop("router", signal.SIGKILL)
    time.sleep(ROUTER_DOWN_S)
    back = time.time()
    topo.laptop.router(topo.certs / "laptop", "--connect", LINK)
    assert wait_until(lambda: topo.remote.counts(back).get("clock", 0) > 0, 10.0)
    time.sleep(RESUME_S + 0.5)
    t_end = time.monotonic()
    time.sleep(1.2)  # a status message from after t_end

    # The robot: a servo frame every tick all along (the frames' sequence numbers have no
    # gap, the gateway skipped hardly a tick), following legs (not held). Arrival gaps are the test
    # process's reading, printed only: a busy machine delays this reader, not the gateway.
    frames = [(at, f) for at, f in list(topo.teensy.frames)
              if t_kill <= at < t_end and f.type is FrameType.PULSES]  # fmt: skip
    seqs = np.array([f.seq for _, f in frames])
    lost = int(np.count_nonzero((np.diff(seqs) & 0xFFFF) != 1))
    expected = (t_end - t_kill) / PERIOD_S
    longest = np.diff([at for at, _ in frames]).max() * 1000
    skipped = skipped_ticks(topo.observer) - skipped
    print(f"servo frames while the laptop's router was away: {len(frames)} of ~{expected:.0f}, "
          f"{lost} sequence gaps, {skipped} skipped ticks; longest gap as read here "
          f"{longest:.0f} ms")  # fmt: skip
    assert lost == 0
    # Ticks the gateway's pacer skips when the machine starves it (counted at any time, with or
    # without the laptop: load average 10 on two cores skipped ~13 of 700 here) are not what
    # the kill may cause, a stretch without frames.
    assert skipped <= 0.03 * expected and len(frames) >= 0.95 * expected
    pulses = topo.teensy.pulses_since(t_kill)
    assert not all(np.array_equal(p, pulses[0]) for p in pulses)

    # The laptop: the agent's and the recorder's clock resume within RESUME_S of the return.
    first_agent = min(t for t in topo.remote.ask("dump")["times"]["clock"] if t >= back)
    topo.laptop.stop("recorder")
    clocks = [r.log_time / 1e9 for r in LogFile(out).messages() if r.suffix == "clock"]
    first_recorded = min(t for t in clocks if t >= back)
    print(f"after the router's return: the agent's first clock {first_agent - back:.2f} s, "
          f"the recorder's {first_recorded - back:.2f} s")  # fmt: skip
    assert first_agent - back < RESUME_S
    assert first_recorded - back < RESUME_S
