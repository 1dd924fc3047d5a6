"""The sim node: runs the stepper (services.sim.stepper) in lockstep with the control chain
and publishes what it returns: the clock, the sensors and the ground truth
(docs/architecture.md, "One tick, in lockstep").

After publishing tick k (clock last) the node takes cmd/joints of tick k (declared
`Timing.THIS_TICK`: waited for as long as the legs service is alive, at most
timing.lockstep_timeout_s for a frozen one), then has the stepper apply it and step;
without it (legs gone or frozen) the tick is missed: counted in `missed_ticks` (status and the
run's end RunInfo), the servos hold the last command. cmd/joints and control/mode are obeyed
only from the legs process the sim locked on to (others: `foreign_commands`), never replayed,
and a tick takes no command stamped after it. With --realtime the ticks are paced to
the wall clock; with --hold-for (an unpaced `hexapod run` passes the recorder) no tick is
published while that service is gone.
"""

from __future__ import annotations

import argparse
import time

from services.sim.stepper import PUBLISHES, Outbox, Stepper
from shared import keys
from shared.config import resolve_run_config
from shared.messages import Clock, Message
from shared.runtime import Node, Service, Tick, Timing, parse_overrides, service_main
from shared.scenario import load_scenario

WAIT_FOR_TIMEOUT_S = 60.0
WAIT_FOR_LOG_S = 5.0


class Sim:
    """The stepper on the bus: waiting for services and commands, pacing, publishing."""

    def __init__(self, node: Node, stepper: Stepper, args: argparse.Namespace) -> None:
        self.node, self.stepper, self.cfg = node, stepper, node.cfg
        self.realtime = args.realtime
        self.wait_for = [s for s in (args.wait_for or "").split(",") if s]
        self.hold_for = [s for s in (args.hold_for or "").split(",") if s]
        self.held_s = 0.0  # wall time the ticks waited for a --hold-for service
        self.cmd = node.subscribe(
            "cmd/joints",
            Timing.THIS_TICK,
            max_age_s=self.cfg.timing.max_age_joints_s,
            lock_on=True,
        )
        # The life cycle's (torque off lets the joints go limp): the latest, never waited for;
        # it changes only on an operator's command, so a run without one stays deterministic.
        # Both obey only the legs process the sim locked on to (docs/architecture.md).
        self.mode = node.subscribe(
            "control/mode", max_age_s=self.cfg.timing.max_age_joints_s, lock_on=True
        )
        self.clock: Clock | None = None  # the latest tick published
        self.heard: set[str] = set()  # services whose status reached us
        self._status_sub = node.session.declare_subscriber(
            f"{keys.PREFIX}/{node.robot}/status/*",
            lambda sample: self.heard.add(str(sample.key_expr).rsplit("/", 1)[-1]),
        )
        self.started = False
        self.finished = False
        self.pace0 = 0.0  # wall (monotonic) time of tick 0, for --realtime

    # --- start and end --------------------------------------------------------------------

    def start(self) -> list[Message]:
        """Wait for the services; the run's start and tick 0 (called from the node's loop,
        once the sim itself is alive)."""
        self.started = True
        self._wait_for_services()
        self.node.state = "running"
        self.pace0 = time.monotonic()
        return [self.stepper.run_start()[1], *self._tick(self.stepper.begin())]

    def _wait_for_services(self) -> None:
        node = self.node
        node.state = "waiting"
        deadline = time.monotonic() + WAIT_FOR_TIMEOUT_S
        next_log = time.monotonic()
        # Alive and heard from: a status reaches us once the service's session knows our
        # subscriptions, and ours know its (runtime.STARTUP_STATUS_PERIOD_S), so tick 0 is
        # lost on no one.
        while missing := [s for s in self.wait_for if s not in node.alive or s not in self.heard]:
            now = time.monotonic()
            if now >= deadline:
                node.log.warning("starting without %s after %.0f s", missing, WAIT_FOR_TIMEOUT_S)
                return
            if now >= next_log:
                node.log.info("waiting for %s", ", ".join(missing))
                next_log = now + WAIT_FOR_LOG_S
            if node.stopping:
                return
            time.sleep(0.05)
        if self.wait_for:
            node.log.info("all of %s alive", ", ".join(self.wait_for))

    def finish(self, completed: bool) -> list[Message]:
        """The end of the run's announcement (once): at the duration, or when stopped early."""
        if not self.started or self.finished:
            return []
        self.finished = True
        self.node.state = "done"
        _, end = self.stepper.run_end(completed, held_s=self.held_s)
        self.node.log.info("run %s: %s", "done" if completed else "stopped", end.details)
        return [end]

    def close(self) -> None:
        self.node.publish(self.finish(completed=False))
        self.stepper.close()

    # --- one tick -------------------------------------------------------------------------

    def step(self) -> list[Message]:
        """Take the command of the current tick, step; the next tick's messages."""
        if not self.started:
            return self.start()
        stepper, period = self.stepper, self.stepper.period
        stamp = stepper.stamp
        # None when stale: the servos hold their last target.
        tick = Tick(self.node, self.clock, timeout_s=self.cfg.timing.lockstep_timeout_s)
        cmd, mode = tick[self.cmd], tick[self.mode]
        missed = cmd is None or cmd.stamp < stamp - period / 2
        if missed:
            self.node.counters.add("missed_ticks")
            why = "frozen" if self.cmd.publisher_alive() else "gone"
            self.node.log_limited("missed", f"tick {stepper.tick} missed: legs {why}; holding")
        if self.realtime:
            time.sleep(max(0.0, self.pace0 + (stepper.tick + 1) * period - time.monotonic()))
        out = stepper.advance(cmd, missed=missed, torque=None if mode is None else mode.torque)
        self._hold_for_services()
        sent = self._tick(out)
        if stepper.done:
            self.node.stop()  # after this step's messages, the last the loop publishes
            return [*sent, *self.finish(completed=True)]
        return sent

    def _hold_for_services(self) -> None:
        """A lockstep run never advances unrecorded: while a --hold-for service (the recorder)
        is gone, the next tick waits for it to return (its token comes after its subscriptions),
        at most timing.lockstep_timeout_s, then goes on and says so."""
        node = self.node
        if not (gone := [s for s in self.hold_for if s not in node.alive]):
            return
        node.log.warning("tick %d waits for %s", self.stepper.tick, ", ".join(gone))
        node.counters.add("holds")
        t0 = time.monotonic()
        deadline = t0 + self.cfg.timing.lockstep_timeout_s
        while [s for s in self.hold_for if s not in node.alive] and not node.stopping:
            if time.monotonic() >= deadline:
                node.log.warning("tick %d goes on without %s", self.stepper.tick, ", ".join(gone))
                break
            time.sleep(0.01)
        self.held_s += time.monotonic() - t0

    def _tick(self, out: Outbox) -> list[Message]:
        """A tick's messages to publish (clock last); the bus time and status follow it."""
        sent = [msg for _, msg in out]
        self.clock = next(msg for msg in reversed(sent) if isinstance(msg, Clock))
        self.node.bus_time = self.stepper.stamp
        self.node.details.update({**self.stepper.stats(), "held_s": self.held_s})
        return sent


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="flat-straight", help="scenario name or YAML path")
    p.add_argument(
        "--duration",
        type=float,
        help="stop after this many sim seconds (default: the scenario's; 0 = forever)",
    )
    p.add_argument("--realtime", action="store_true", help="also pace ticks to the wall clock")
    p.add_argument("--gui", action="store_true", help="open the pybullet window")
    p.add_argument(
        "--hold-for",
        default="",
        metavar="A,B",
        help="services without which no tick is published (lockstep runs hold for the recorder "
        "while it restarts, at most timing.lockstep_timeout_s)",
    )
    p.add_argument(
        "--wait-for",
        default="",
        metavar="A,B,C",
        help=f"services that must be alive before tick 0 (waits up to {WAIT_FOR_TIMEOUT_S:.0f} s)",
    )


def build(node: Node, args: argparse.Namespace) -> Service:
    scenario = load_scenario(args.scenario)
    # Started by hand without a run config, the sim still honours the scenario's overrides;
    # a launcher's run config already holds them (shared.config.resolve_run_config).
    node.cfg = resolve_run_config(args.config, scenario, parse_overrides(args.set))
    stepper = Stepper(
        node.cfg,
        scenario,
        duration_s=args.duration,
        realtime=args.realtime,
        gui=args.gui,
        count=node.counters.add,
    )
    sim = Sim(node, stepper, args)
    node.on_shutdown(sim.close)
    return Service(outputs=PUBLISHES, step=sim.step)


def main() -> int:
    return service_main(
        "sim", "pybullet simulator: physics, sensors, ground truth.", build, add_args
    )
