"""Leg motion controller node: clock-triggered, syncs control/feet of this tick and takes
control/tilt of the previous tick (so the tilt service is not on the tick's critical path),
publishes cmd/joints every tick (stamp and tick of the clock).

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
from shared.messages import Clock, JointCommand
from shared.runtime import Node, service_main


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


def build(node: Node, args: argparse.Namespace) -> None:
    timing = node.cfg.timing
    feet_in = node.subscribe("control/feet", max_age_s=timing.max_age_feet_s, actuating=True)
    tilt_in = node.subscribe("control/tilt", max_age_s=timing.max_age_command_s, actuating=True)
    out = node.publisher("cmd/joints")
    legs = node.per_epoch(lambda: LegController(node.cfg))  # a restarted sim stands neutral

    def on_tick(clock: Clock) -> None:
        (feet,) = node.sync(clock, feet_in)
        tilt = node.previous(clock, tilt_in)  # one tick late: tilt stays off the tick's path
        result = legs.current.update(
            clock.period_s,
            None if feet is None else feet.feet,
            None if tilt is None else (tilt.roll, tilt.pitch),
        )
        report(node, result)
        out.put(JointCommand(stamp=clock.stamp, tick=clock.tick, position=result.joints))

    node.on_clock(on_tick)


def main() -> int:
    return service_main("legs", "Leg motion controller (paper sec. 3.2, eq. 15).", build)
