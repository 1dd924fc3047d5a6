"""Foot trajectory planner node: clock-triggered, in lockstep with the sim.

Per tick k: take control/motion of tick k-1 (`Node.previous`: deterministic, and guidance
stays off the tick's critical path sim -> planner -> legs; stale beyond
timing.max_age_command_s = zero command, i.e. a halt) and control/tilt of tick k-1 (the
command the legs apply with this tick's targets: it defines the plan frame, see
`heights`), the latest fresh sensors/lps and sensors/imu, advance the core, publish
control/feet (stamp and tick of the clock).
At the start of every swing the core's foothold request goes out as control/footholds; in
lockstep the node then waits for the height/reply of that request (only while the height
service is alive) and plans the swing with it. Off lockstep, or when the reply comes late,
the reply is applied when it arrives by re-solving the rest of the swing.

Status: state = gait state; details = step index and frequency, `unknown_heights` (swings
that landed without a known terrain height), `late_height_replies`.

control/motion is actuating: a replayed command must not make the robot walk.
"""

from __future__ import annotations

import argparse

from services.planner.estimator import INITIAL_AVERAGE_S
from services.planner.planner import FootPlanner
from shared.messages import Clock, HeightReply
from shared.runtime import Node, service_main


def build(node: Node, args: argparse.Namespace) -> None:
    timing = node.cfg.timing
    motion = node.subscribe("control/motion", max_age_s=timing.max_age_command_s, actuating=True)
    lps = node.subscribe("sensors/lps", max_age_s=timing.max_age_lps_s)
    imu = node.subscribe("sensors/imu", max_age_s=timing.max_age_imu_s)
    tilt = node.subscribe("control/tilt", max_age_s=timing.max_age_command_s)
    replies = node.subscribe("height/reply")
    feet_out = node.publisher("control/feet")
    footholds_out = node.publisher("control/footholds")
    # A steady first pose; a new one after a sim restart (its fixes start again at 0 s).
    planner = node.per_epoch(lambda: FootPlanner(node.cfg, initial_average_s=INITIAL_AVERAGE_S))

    def on_reply(reply: HeightReply) -> None:
        planner.current.apply_heights(reply)  # a repeat of what the tick applied is ignored

    def on_tick(clock: Clock) -> None:
        fix, attitude = node.sync(clock, lps, imu)  # this tick's samples
        now, core = clock.stamp, planner.current
        command = node.previous(clock, motion)  # one tick late: see the module docstring
        tilted = node.previous(clock, tilt)  # what the legs apply this tick, as they take it
        request = core.advance(now, clock.period_s, command, fix, attitude, tilted)
        if request is not None:
            footholds_out.put(request)
            if clock.lockstep:
                reply = replies.wait_stamp(now)
                if reply is not None:
                    core.apply_heights(reply)
        targets = core.targets(now, clock.tick)
        feet_out.put(targets)
        node.state = targets.state
        node.details.update(core.details())

    node.on(replies, on_reply)
    node.on_clock(on_tick)


def main() -> int:
    return service_main(
        "planner", "Foot trajectory planner (paper sec. 3.1, eqs. 1-10, sec. 3.1.3).", build
    )
