"""The operator's life cycle of the robot, the same in the sim and on hardware (design point 10).

    power-up (hardware always) --> DISARMED --arm--> ARMING --> STANDING_UP --> READY
                                      ^                                         |
                                      +--------- SITTING <------disarm----------+
    estop, from any state but DISARMED --> ESTOP --arm--> ARMING (disarm: DISARMED at once)

legs own the state (`services/legs/lifecycle.py`) and publish it (`control/mode`) on every
change, with the joint command of that tick, and between changes every `timing.mode_period_s`
(`ModeBeat`); the sim and the gateway latch an e-stop themselves, from `operator/command`, so it
holds within one control tick even when legs are gone.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

HARDWARE_CLOCK = "hw_gateway"  # the clock source that is the real robot


class RobotState(enum.Enum):
    """What the robot is doing with its servos."""

    DISARMED = "disarmed"  # torque off: no servo is driven (the boot state on hardware)
    ARMING = "arming"  # torque on: every joint ramps slowly from where it is to the seated pose
    STANDING_UP = "standing_up"  # seated -> standing: the body rises with the feet in place
    READY = "ready"  # standing or walking: the joints follow the planner
    SITTING = "sitting"  # standing -> seated, then DISARMED
    ESTOP = "estop"  # latched: every servo holds where it was; only `arm` (or disarm) leaves it

    @property
    def torque(self) -> bool:
        """The servos are driven in this state."""
        return self is not RobotState.DISARMED


class OperatorAction(enum.Enum):
    """What an operator may ask (`operator/command`)."""

    ARM = "arm"  # DISARMED or ESTOP -> ARMING: stand up, then stand still
    DISARM = "disarm"  # stop, sit down, release torque (ESTOP: release at once)
    STOP = "stop"  # end the mission or jog: halt in place, standing
    ESTOP = "estop"  # hold every servo where it is, now; latched until `arm`
    WALK = "walk"  # a jog: walk at the command's speed, crab and yaw rate until `stop`


# Actions that may move the robot: refused when older than lifecycle.max_age_operator_s.
MOVING_ACTIONS = frozenset((OperatorAction.ARM, OperatorAction.WALK))


def too_old(action: OperatorAction, stamp: float, bus_time: float, max_age_s: float) -> bool:
    """An arm or a walk stamped more than `max_age_s` before bus time `bus_time` (s): refused,
    as it would start the robot late (a stop, disarm or e-stop is taken whatever its age)."""
    return action in MOVING_ACTIONS and bus_time - stamp > max_age_s


STAMP_EPS_S = 1e-6  # s: stamps closer than this are the same instant


@dataclass
class ModeBeat:
    """When legs publish `control/mode`: on a change of state, torque or e-stop at once, else
    once `period_s` of bus time has passed since the last one (a repeat says only "legs are
    alive and unchanged"; every reader's maximum age is over twice the period)."""

    period_s: float
    last: Any | None = None  # the RobotMode published last

    def due(self, mode: Any) -> bool:
        """Publish `mode` (a RobotMode) now? Remembers it when it is."""
        last = self.last
        if (
            last is not None
            and (last.state, last.torque, last.estop) == (mode.state, mode.torque, mode.estop)
            and 0.0 <= mode.stamp - last.stamp < self.period_s - STAMP_EPS_S
        ):
            return False
        self.last = mode
        return True


def following(mode: object | None) -> bool:
    """The legs follow the controllers: READY, or no control/mode to say otherwise (legs
    gone: nothing moves anyway). `mode`: a RobotMode or None."""
    return mode is None or getattr(mode, "state", None) == RobotState.READY.value


ROBOT_STATES = tuple(s.value for s in RobotState)
OPERATOR_ACTIONS = tuple(a.value for a in OperatorAction)
