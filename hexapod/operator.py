"""The operator's commands (shared/lifecycle.py): `hexapod arm`, `disarm`, `stop`, `estop`,
`walk` and `mission FILE`, on the robot's bus (the hub of $HEXAPOD_ZENOH_PORT, or
$ZENOH_CONFIG's).

Each is an `operator/command` (a `mission` a Mission) stamped with the bus time of the robot's
latest clock; `arm` and `disarm` then follow `control/mode` until the robot stands (`ready`) or
has sat down (`disarmed`), and `estop` until legs confirm it is latched. Exit 0 when the robot
got there, 1 when it did not in time, 2 for a bad argument or file."""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable

from hexapod.launch import robot_id
from hexapod.operator_link import (
    CLOCK_WAIT_S,
    ESTOP_CLOCK_WAIT_S,
    OperatorLink,
    confirmed,
    follow_mode,
)
from shared import keys
from shared.lifecycle import OperatorAction, RobotState
from shared.scenario import load_mission

MODE_WAIT_S = 0.5  # s: how long walk and mission look for legs' control/mode


def _open(args: argparse.Namespace) -> OperatorLink:
    return OperatorLink(robot_id(args.robot))


def _on_the_clock(args: argparse.Namespace, act: Callable[[OperatorLink, float], int]) -> int:
    """Open the operator's link, wait for the robot's clock (none: say so, exit 1) and run
    `act(link, bus time)`; the link is closed whatever happens."""
    link = _open(args)
    try:
        stamp = link.bus_time()
        return _no_clock(link) if stamp is None else act(link, stamp)
    finally:
        link.close()


def _no_clock(link: OperatorLink) -> int:
    print(
        f"hexapod: no clock on {keys.key('clock', link.robot)} within {CLOCK_WAIT_S:.0f} s: "
        "is the robot up (hexapod up)?",
        file=sys.stderr,
    )
    return 1


def cmd_lifecycle(args: argparse.Namespace) -> int:
    """arm, disarm: send, then follow the robot to its goal state."""
    action, goal = {
        "arm": (OperatorAction.ARM, RobotState.READY),
        "disarm": (OperatorAction.DISARM, RobotState.DISARMED),
    }[args.command]

    def act(link: OperatorLink, stamp: float) -> int:
        sent = link.command(action, stamp)
        if args.no_wait or follow_mode(link, sent, goal, args.timeout):
            return 0
        state = link.mode.state if link.mode is not None else "no control/mode (legs down?)"
        print(f"hexapod {args.command}: not {goal.value} after {args.timeout:g} s: {state}")
        return 1

    return _on_the_clock(args, act)


def cmd_estop(args: argparse.Namespace) -> int:
    """Send at once (with the latest clock's stamp if one comes quickly, else wall time, which
    is the bus time on hardware), then report whether legs confirm the latch."""
    link = _open(args)
    try:
        stamp = link.bus_time(ESTOP_CLOCK_WAIT_S)
        link.command(OperatorAction.ESTOP, time.time() if stamp is None else stamp)
        if link.wait(lambda: link.mode is not None and link.mode.estop, args.timeout):
            print(f"robot {link.robot}: e-stop latched ({link.mode.state}); `hexapod arm` to go on")
            return 0
        print(f"hexapod estop: sent; no confirmation from legs within {args.timeout:g} s")
        return 1
    finally:
        link.close()


def _guidance_does(link: OperatorLink, states: tuple[str, ...], waypoints: int | None = None):  # type: ignore[no-untyped-def]
    """A condition: guidance's progress (after now) is in one of `states` (and has
    `waypoints` of a mission)."""
    before = link.progress

    def done() -> bool:
        p = link.progress
        return (
            p is not None
            and p is not before
            and p.state in states
            and (waypoints is None or p.waypoints_total == waypoints)
        )

    return done


def _not_ready(link: OperatorLink, what: str) -> bool:
    """The robot does not stand ready (legs say so): a walk or a mission is refused (guidance
    would refuse it too), with what to do."""
    link.wait(lambda: link.mode is not None, MODE_WAIT_S)
    if link.mode is None or link.mode.state == RobotState.READY.value:
        return False
    print(f"hexapod {what}: robot {link.robot} is {link.mode.state}: `hexapod arm` first",
          file=sys.stderr)  # fmt: skip
    return True


def _unconfirmed(what: str) -> int:
    print(f"hexapod: {what} sent twice, not taken up by guidance (is it running?)", file=sys.stderr)
    return 1


def cmd_stop(args: argparse.Namespace) -> int:
    def act(link: OperatorLink, stamp: float) -> int:
        send = lambda: link.command(OperatorAction.STOP, stamp)  # noqa: E731
        if not confirmed(link, send, _guidance_does(link, ("idle",))):
            return _unconfirmed("stop")
        print(f"robot {link.robot}: stopped (halts in place)")
        return 0

    return _on_the_clock(args, act)


def cmd_walk(args: argparse.Namespace) -> int:
    jog = dict(speed=args.speed, crab=math.radians(args.crab), yaw_rate=math.radians(args.yaw_rate))
    seq = time.time_ns() // 1_000_000  # one jog: a resend is the same command

    def act(link: OperatorLink, stamp: float) -> int:
        if _not_ready(link, "walk"):
            return 1
        send = lambda: link.command(OperatorAction.WALK, stamp, seq=seq, **jog)  # noqa: E731
        if not confirmed(link, send, _guidance_does(link, ("jog",))):
            return _unconfirmed("walk")
        print(f"robot {link.robot}: walking until `hexapod stop`")
        return 0

    return _on_the_clock(args, act)


def cmd_mission(args: argparse.Namespace) -> int:
    waypoints, final_deg = load_mission(args.file)  # a bad file: one line, exit 2 (cli)
    final = None if final_deg is None else math.radians(final_deg)

    def act(link: OperatorLink, stamp: float) -> int:
        if _not_ready(link, "mission"):
            return 1
        states = ("tracking", "turning", "stale_stop", "done")
        taken = _guidance_does(link, states, len(waypoints))
        if not confirmed(link, lambda: link.mission(stamp, waypoints, final), taken):
            return _unconfirmed("mission")
        print(f"robot {link.robot}: mission of {len(waypoints)} waypoints taken")
        return 0

    return _on_the_clock(args, act)


def _bounded(lo: float, hi: float) -> Callable[[str], float]:
    def parse(text: str) -> float:
        value = float(text)
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{text} is outside [{lo:g}, {hi:g}]")
        return value

    return parse


def register(sub: argparse._SubParsersAction) -> None:
    def add(
        name: str, func: Callable[[argparse.Namespace], int], text: str
    ) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=text, description=f"{text}\n\n{__doc__}",
                           formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
        p.add_argument("--robot", help="robot id (default: $HEXAPOD_ROBOT or the config name)")
        p.set_defaults(func=func)
        return p

    for name, text, timeout in (
        ("arm", "power the servos, ramp slowly to the seated pose and stand up", 30.0),
        ("disarm", "stop, sit down and release the servos' torque", 30.0),
    ):
        p = add(name, cmd_lifecycle, text)
        p.add_argument("--timeout", type=_bounded(0.1, 600.0), default=timeout,
                       help=f"seconds to follow the robot (default {timeout:g})")  # fmt: skip
        p.add_argument("--no-wait", action="store_true", help="send and return at once")
    p = add("estop", cmd_estop, "hold every servo where it is, now; latched until `hexapod arm`")
    p.add_argument("--timeout", type=_bounded(0.1, 60.0), default=1.0,
                   help="seconds to wait for the latch's confirmation (default 1)")  # fmt: skip
    add("stop", cmd_stop, "end the mission or jog: the robot halts in place, standing")
    p = add("walk", cmd_walk, "jog: walk at a speed, crab angle and yaw rate until `hexapod stop`")
    p.add_argument("--speed", type=_bounded(-2.0, 2.0), default=0.05, help="m/s (default 0.05)")
    p.add_argument("--crab", type=_bounded(-180.0, 180.0), default=0.0,
                   help="deg from the body's +x, counter-clockwise (default 0); beyond what "
                   "the camera covers guidance first turns the body toward it")  # fmt: skip
    p.add_argument("--yaw-rate", type=_bounded(-180.0, 180.0), default=0.0,
                   help="deg/s, counter-clockwise (default 0)")  # fmt: skip
    p = add("mission", cmd_mission, "send a mission: waypoints the robot walks to, in order")
    p.add_argument(
        "file",
        help="YAML file: waypoints: [[x, y], ...] (world m), optionally final_heading_deg: "
        "the world yaw to turn to in place at the last waypoint (deg, CCW from east)",
    )
