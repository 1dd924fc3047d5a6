"""The operator's end of the bus (`OperatorLink`): the robot's latest clock and life-cycle
mode, and operator commands out; used by the operator's commands (hexapod/operator.py) and by
`hexapod up --hardware`, which sits the robot down before it stops."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np
import zenoh

from shared import keys
from shared import messages as m
from shared.lifecycle import OperatorAction, RobotState
from shared.runtime import BusOptions, zenoh_config

CLOCK_WAIT_S = 3.0  # s: how long a command looks for the robot's clock
ESTOP_CLOCK_WAIT_S = 0.1  # s: an e-stop waits at most this long for a clock, then goes anyway
RESEND_S = 1.0  # s: a command the robot has not taken up yet is sent again this often


class OperatorLink:
    """The operator's end of the bus: the robot's latest clock and mode; commands out."""

    def __init__(self, robot: str, bus: BusOptions | None = None) -> None:
        self.robot = robot
        self.session = zenoh.open(zenoh_config("peer", bus or BusOptions.from_env()))
        self.clock: m.Clock | None = None
        self.mode: m.RobotMode | None = None
        self.progress: m.GuidanceProgress | None = None
        self.gateway: m.ServiceStatus | None = None  # status/hw_gateway: the real robot's
        self._changed = threading.Condition()
        self._subs = [
            self.session.declare_subscriber(keys.key("clock", robot), self._on(m.Clock, "clock")),
            self.session.declare_subscriber(
                keys.key("control/mode", robot), self._on(m.RobotMode, "mode")
            ),
            self.session.declare_subscriber(
                keys.key("guidance/progress", robot), self._on(m.GuidanceProgress, "progress")
            ),
            self.session.declare_subscriber(
                keys.status_key("hw_gateway", robot), self._on(m.ServiceStatus, "gateway")
            ),
        ]
        self._publishers = {
            s: self.session.declare_publisher(keys.key(s, robot))
            for s in ("operator/command", "mission")
        }

    def _on(self, cls: type[m.Message], attr: str) -> Callable[[zenoh.Sample], None]:
        def handler(sample: zenoh.Sample) -> None:
            try:
                msg = m.decode(cls, sample.payload.to_bytes())
            except m.DecodeError:
                return
            with self._changed:
                setattr(self, attr, msg)
                self._changed.notify_all()

        return handler

    def gateway_armed(self) -> bool | None:
        """The hardware gateway drives the servos (None: no gateway heard: the sim)."""
        if self.gateway is None:
            return None
        return str(self.gateway.details.get("arming", "")).startswith("armed")

    def wait(self, cond: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        with self._changed:
            while not cond():
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._changed.wait(left)
        return True

    def bus_time(self, timeout_s: float = CLOCK_WAIT_S) -> float | None:
        """The stamp of the robot's latest clock, waiting up to `timeout_s` for one."""
        self.wait(lambda: self.clock is not None, timeout_s)
        return None if self.clock is None else self.clock.stamp

    def command(
        self, action: OperatorAction, stamp: float, speed: float = 0.0, crab: float = 0.0,
        yaw_rate: float = 0.0, seq: int | None = None,
    ) -> m.OperatorCommand:  # fmt: skip
        """Publish one operator command; `seq` defaults to wall-clock milliseconds, which grow
        from one command to the next whichever terminal sends them."""
        msg = m.OperatorCommand(
            stamp=stamp,
            action=action.value,
            seq=time.time_ns() // 1_000_000 if seq is None else seq,
            speed=speed,
            crab=crab,
            yaw_rate=yaw_rate,
        )
        self._publishers["operator/command"].put(msg.encode())
        return msg

    def mission(
        self, stamp: float, waypoints: list[list[float]], final_heading: float | None = None
    ) -> None:
        """Send a mission: `waypoints` world x y (m), `final_heading` (rad, world yaw) or None."""
        msg = m.Mission(
            stamp=stamp,
            waypoints=np.array(waypoints, dtype="<f8").reshape(-1, 2),
            final_heading=np.array([] if final_heading is None else [final_heading], "<f8"),
        )
        self._publishers["mission"].put(msg.encode())

    def close(self) -> None:
        self.session.close()


def confirmed(link: OperatorLink, send: Callable[[], object], done: Callable[[], bool]) -> bool:
    """`send()`, and once more if `done()` is not true after RESEND_S (a session that has just
    opened may put before its route to the subscriber is up); True once `done()` is."""
    for _ in range(2):
        send()
        if link.wait(done, RESEND_S if _ == 0 else 2 * RESEND_S):
            return True
    return False


# The states in which legs have taken an operator action up (its goal on the way).
TAKEN_UP = {
    RobotState.READY: ("arming", "standing_up", "ready"),
    RobotState.DISARMED: ("sitting", "disarmed"),
}


def follow_mode(
    link: OperatorLink, sent: m.OperatorCommand, goal: RobotState, timeout_s: float
) -> bool:
    """Print each life-cycle state the robot goes through until `goal` (for READY on the real
    robot, also the gateway armed). The command is sent again every RESEND_S, under its seq
    and stamped anew, until legs and the gateway have taken it up: a fresh session can put
    before its routes are up, and a loaded robot may take longer than the command's age allows.
    True when `goal` came in time."""
    t0 = last = time.monotonic()
    shown: str | None = None
    while (now := time.monotonic()) < t0 + timeout_s:
        link.wait(lambda s=shown: link.mode is not None and link.mode.state != s, 0.2)
        mode = link.mode
        if mode is not None and mode.state != shown:
            shown = mode.state
            print(f"robot {link.robot}: {shown}", flush=True)
        gateway_ok = goal is not RobotState.READY or link.gateway_armed() is not False
        if shown == goal.value and gateway_ok:
            return True
        if now - last >= RESEND_S and not (shown in TAKEN_UP[goal] and gateway_ok):
            link.command(
                OperatorAction(sent.action), link.bus_time(0.0) or sent.stamp, seq=sent.seq
            )
            last = now
    return False


def sit_down(robot: str, timeout_s: float, report: Callable[[str], None]) -> bool:
    """Disarm and wait until legs report the robot seated and released (`hexapod up
    --hardware` on Ctrl-C, before its services stop). True when it got there; at once when
    no control/mode comes (legs down: nothing to sit) or it is disarmed already."""
    link = OperatorLink(robot)
    try:
        if not link.wait(lambda: link.mode is not None, 1.0) or link.mode is None:
            report("no control/mode from legs: stopping without sitting down")
            return False
        if link.mode.state == RobotState.DISARMED.value:
            return True
        report("sitting down before stopping (Ctrl-C again stops at once)")
        stamp = link.bus_time(0.5)
        link.command(OperatorAction.DISARM, time.time() if stamp is None else stamp)
        done = link.wait(
            lambda: link.mode is not None and link.mode.state == RobotState.DISARMED.value,
            timeout_s,
        )
        report("seated, torque released" if done else f"not seated after {timeout_s:g} s")
        return done
    finally:
        link.close()
