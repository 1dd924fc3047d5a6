"""Leg motion controller node: each tick, control/feet of this tick and control/tilt of the
previous tick (so the tilt service is not on the tick's critical path) -> cmd/joints (stamp
and tick of the clock).

Counters (status/legs): `unreachable` (leg-ticks clamped onto the reachable annulus), `limited`
(joint-ticks clipped to a limit), `rate_limited` (joint-ticks slowed to the servo speed),
`nonfinite` (joint-ticks replaced by the last good command), `clipped` (joint-ticks of the final
command clipped to the limits: 0 unless a step before misbehaved), `tilt_clamped` (ticks whose
tilt command exceeded tilt.max_deg). `details` names the legs and joints of the latest tick.

Both inputs are actuating: a replayed control/feet or control/tilt must not turn into a live,
unmarked joint command.
"""

from __future__ import annotations

import argparse

import numpy as np

from services.legs.core import LegController, LegOutput
from shared.messages import JointCommand
from shared.runtime import Node, Service, Tick, Timing, service_main


def report(node: Node, out: LegOutput) -> None:
    """Status counters and details of one tick."""
    node.state = out.state.value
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
    timing = node.cfg.timing
    feet_in = node.subscribe(
        "control/feet", Timing.THIS_TICK, max_age_s=timing.max_age_feet_s, actuating=True
    )
    tilt_in = node.subscribe(
        "control/tilt", Timing.PREVIOUS_TICK, max_age_s=timing.max_age_command_s, actuating=True
    )
    legs = node.per_epoch(lambda: LegController(node.cfg))  # a restarted sim stands neutral

    def on_tick(tick: Tick) -> list[JointCommand]:
        clock, feet, tilt = tick.clock, tick[feet_in], tick[tilt_in]
        result = legs.current.update(
            clock.period_s,
            None if feet is None else feet.feet,
            None if tilt is None else (tilt.roll, tilt.pitch),
        )
        report(node, result)
        return [JointCommand(stamp=clock.stamp, tick=clock.tick, position=result.joints)]

    return Service(outputs=["cmd/joints"], tick=on_tick)


def main() -> int:
    return service_main("legs", "Leg motion controller (paper sec. 3.2, eq. 15).", build)
