"""Foot trajectory planner node, in lockstep with the sim.

Per tick k: control/motion of tick k-1 (`Timing.PREVIOUS_TICK`: guidance stays off the tick's
critical path sim -> planner -> legs; stale beyond timing.max_age_command_s = zero command,
i.e. a halt) and control/tilt of tick k-1 (the command the legs apply with this tick's
targets: it defines the plan frame, see `heights`), this tick's sensors/lps and sensors/imu
-> the core -> control/feet (stamp and tick of the clock).
At the start of every swing the core's foothold request is a round trip (`Node.exchange`):
control/footholds out, height/reply back within the tick in lockstep (while the height service
is alive), and the swing is planned with it. Off lockstep, or when the reply comes late, the
reply is applied when it arrives by re-solving the rest of the swing.

Status: state = gait state; details = step index and frequency, `unknown_heights` (swings
that landed without a known terrain height), `late_height_replies`, `raised_swings` (swings
raised over terrain standing under their path), `swing_clearance_short` (swings left
short of clearance at some point of their path: out of the leg's reach), `moved_footholds`
(footholds moved off an edge) and `remembered_heights` (foothold heights the reply did not
measure, taken from the terrain memory).

control/motion is actuating: a replayed command must not make the robot walk.
"""

from __future__ import annotations

import argparse

from services.planner.estimator import INITIAL_AVERAGE_S
from services.planner.planner import FootPlanner
from shared.lifecycle import following
from shared.messages import FootTargets, HeightReply
from shared.runtime import Node, Service, Tick, Timing, service_main


def build(node: Node, args: argparse.Namespace) -> Service:
    timing = node.cfg.timing
    motion = node.subscribe(
        "control/motion", Timing.PREVIOUS_TICK, max_age_s=timing.max_age_command_s, actuating=True
    )
    lps = node.subscribe("sensors/lps", Timing.THIS_TICK, max_age_s=timing.max_age_lps_s)
    imu = node.subscribe("sensors/imu", Timing.THIS_TICK, max_age_s=timing.max_age_imu_s)
    tilt = node.subscribe("control/tilt", Timing.PREVIOUS_TICK, max_age_s=timing.max_age_command_s)
    # Legs' life cycle: outside READY the legs do not follow, and the plan starts anew. The
    # latest, never waited for (legs answer after the planner: a wait would be a cycle).
    mode = node.subscribe("control/mode", max_age_s=timing.max_age_command_s)
    heights = node.exchange("control/footholds", "height/reply")
    # A steady first pose; a new one after a sim restart (its fixes start again at 0 s).
    planner = node.per_epoch(lambda: FootPlanner(node.cfg, initial_average_s=INITIAL_AVERAGE_S))

    def on_late_reply(reply: HeightReply, _tick: Tick) -> None:
        planner.current.apply_heights(reply)

    def on_tick(tick: Tick) -> list[FootTargets]:
        if not following(tick[mode]):
            planner.renew()  # stand on the nominal stance once the legs take over again
        clock, core = tick.clock, planner.current
        # control/tilt: what the legs apply this tick, as they take it
        request = core.advance(
            clock.stamp, clock.period_s, tick[motion], tick[lps], tick[imu], tick[tilt]
        )
        if request is not None:
            reply = tick.ask(heights, request)
            if reply is not None:
                core.apply_heights(reply)
        targets = core.targets(clock.stamp, clock.tick)
        node.state = targets.state
        node.details.update(core.details())
        return [targets]

    return Service(outputs=["control/feet"], tick=on_tick, on={heights.replies: on_late_reply})


def main() -> int:
    return service_main(
        "planner", "Foot trajectory planner (paper sec. 3.1, eqs. 1-10, sec. 3.1.3).", build
    )
