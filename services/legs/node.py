"""Leg motion controller node: each tick, control/feet of this tick and control/tilt of the
previous tick (so the tilt service is not on the tick's critical path) -> control/mode and
cmd/joints (stamp and tick of the clock).

The robot's life cycle (shared/lifecycle.py, `services.legs.lifecycle`) lives here, the one
publisher of joint commands: operator/command's arm, disarm and estop move it; outside READY
the joints come from the life cycle (arming ramp, stand-up, sit-down, hold), in READY from the
planner's targets. With the hardware gateway's clock the robot powers up DISARMED.

Counters (status/legs): `unreachable` (leg-ticks clamped onto the reachable annulus), `limited`
(joint-ticks clipped to a limit), `rate_limited` (joint-ticks slowed to the servo speed),
`nonfinite` (joint-ticks replaced by the last good command), `clipped` (joint-ticks of the final
command clipped to the limits: 0 unless a step before misbehaved), `tilt_clamped` (ticks whose
tilt command exceeded tilt.max_deg), `operator:<action>` (actions applied), `operator_refused`
(an arm or walk older than lifecycle.max_age_operator_s). `details` names the legs and joints of
the latest tick.

Inputs that move the robot are actuating: a replayed control/feet, control/tilt or operator
command must not turn into a live, unmarked joint command.
"""

from __future__ import annotations

import argparse

import numpy as np

from services.legs.core import LegController, LegOutput
from services.legs.lifecycle import LifeCycle
from shared.lifecycle import HARDWARE_CLOCK, ModeBeat, OperatorAction, RobotState, too_old
from shared.messages import JointCommand, Message, OperatorCommand, RobotMode
from shared.runtime import Node, Service, Tick, Timing, service_main


def report(node: Node, out: LegOutput) -> None:
    """Status counters and details of one tracking tick."""
    for name, mask in (
        ("unreachable", out.unreachable),
        ("limited", out.limited),
        ("rate_limited", out.rate_limited),
        ("nonfinite", out.nonfinite),
        ("clipped", out.clipped),
        ("tilt_clamped", np.array([out.tilt_clamped])),
    ):
        n = int(np.count_nonzero(mask))
        if n:
            node.counters.add(name, n)
    node.details["unreachable_legs"] = [int(i) + 1 for i in np.flatnonzero(out.unreachable)]
    node.details["limited_joints"] = [int(i) for i in np.flatnonzero(out.limited)]


def build(node: Node, args: argparse.Namespace) -> Service:
    cfg, timing = node.cfg, node.cfg.timing
    feet_in = node.subscribe(
        "control/feet", Timing.THIS_TICK, max_age_s=timing.max_age_feet_s, actuating=True
    )
    tilt_in = node.subscribe(
        "control/tilt", Timing.PREVIOUS_TICK, max_age_s=timing.max_age_command_s, actuating=True
    )
    operator = node.subscribe("operator/command", actuating=True)
    joints_in = node.subscribe("sensors/joints", max_age_s=timing.max_age_joints_s)
    legs = node.per_epoch(lambda: LegController(cfg))  # a restarted sim stands neutral
    life = node.per_epoch(lambda: LifeCycle(cfg, RobotState(cfg.lifecycle.power_up)))
    beat = node.per_epoch(lambda: ModeBeat(timing.mode_period_s))

    def on_operator(msg: OperatorCommand, _tick: Tick) -> None:
        action = OperatorAction(msg.action)
        if too_old(action, msg.stamp, node.bus_time, cfg.lifecycle.max_age_operator_s):
            node.counters.add("operator_refused")
            node.log.warning(
                "%s stamped %.1f s ago: refused", action.value, node.bus_time - msg.stamp
            )
            return
        measured = joints_in.fresh(node.bus_time)
        if life.current.request(action, None if measured is None else measured.position):
            node.counters.add(f"operator:{action.value}")
            node.log.info("%s: %s", action.value, life.current.state.value)

    def on_tick(tick: Tick) -> list[Message]:
        clock, core = tick.clock, life.current
        if HARDWARE_CLOCK in node.alive:
            core.on_hardware()
        if core.tracking:
            feet, tilt = tick[feet_in], tick[tilt_in]
            result = legs.current.update(
                clock.period_s,
                None if feet is None else feet.feet,
                None if tilt is None else (tilt.roll, tilt.pitch),
            )
            report(node, result)
            standing = feet is not None and feet.state == "standing"
            q = core.follow(result.joints, None if feet is None else feet.feet, standing)
            node.state = result.state.value
        else:
            q = core.move(clock.period_s)
            legs.current.hold(q)
            node.state = core.state.value
        mode = RobotMode(
            stamp=clock.stamp,
            tick=clock.tick,
            state=core.state.value,
            torque=core.state.torque,
            estop=core.estop,
        )
        node.details["life_cycle"] = core.state.value
        command = JointCommand(stamp=clock.stamp, tick=clock.tick, position=q.copy())
        return [mode, command] if beat.current.due(mode) else [command]

    return Service(outputs=["control/mode", "cmd/joints"], tick=on_tick, on={operator: on_operator})


def main() -> int:
    return service_main("legs", "Leg motion controller (paper sec. 3.2, eq. 15).", build)
