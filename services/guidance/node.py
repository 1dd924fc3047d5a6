"""Guidance controller node: each tick, this tick's sensors/imu and sensors/lps ->
control/motion and guidance/progress (and guidance/mission, the ground track, when a mission
starts); a `mission` message is an event.

`--scenario` loads a scenario: its `commands` drive script mode, its `waypoints` are the first
mission. A Mission message replaces the current mission at any time.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Collection

import numpy as np

from services.guidance.core import Guidance, StepEnds, Turning
from shared.lifecycle import HARDWARE_CLOCK, OperatorAction, following, too_old
from shared.messages import Message, Mission, MotionCommand, OperatorCommand
from shared.runtime import Node, Service, Tick, Timing, service_main
from shared.scenario import Scenario, ScenarioError, load_scenario

REFUSED = "refused: hardware clock"  # details["script"] of a refused scenario


def script_refused(alive: Collection[str], script_on_hardware: bool) -> bool:
    """A scenario may not run: the hardware gateway is alive and `--script-on-hardware` was
    not given (its script times would be compared with the robot's wall clock)."""
    return HARDWARE_CLOCK in alive and not script_on_hardware


def scenario_arg(name_or_path: str) -> Scenario:
    """argparse type: a bad scenario is a usage error, before the node opens."""
    try:
        return load_scenario(name_or_path)
    except ScenarioError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario",
        type=scenario_arg,
        metavar="NAME",
        help="scenarios/<NAME>.yaml or a path to a scenario YAML: its commands (script mode) "
        "or waypoints (the first mission); without it and without a mission: stand still; "
        "refused on the hardware clock (hw_gateway) unless --script-on-hardware",
    )
    p.add_argument(
        "--script-on-hardware",
        action="store_true",
        help="run the --scenario's script and waypoints on the real robot (hw_gateway) too",
    )


def build(node: Node, args: argparse.Namespace) -> Service:
    cfg = node.cfg
    imu = node.subscribe("sensors/imu", Timing.THIS_TICK, max_age_s=cfg.timing.max_age_imu_s)
    lps = node.subscribe("sensors/lps", Timing.THIS_TICK, max_age_s=cfg.timing.max_age_lps_s)
    mission = node.subscribe("mission")
    # The planner's step phase: a turn in place ends (the walk begins) at a step's end.
    feet = node.subscribe("control/feet", Timing.PREVIOUS_TICK, max_age_s=cfg.timing.max_age_feet_s)
    operator = node.subscribe("operator/command", actuating=True)
    # Legs' life cycle: a walk or a mission only for a robot that stands ready (not one
    # disarmed or e-stopped: it would walk off the moment it is armed again).
    mode = node.subscribe("control/mode", max_age_s=cfg.timing.max_age_command_s)
    # the latest Mission's (waypoints, final heading), kept over clock epochs
    missions: list[tuple[np.ndarray, float | None]] = []
    scenario: list[Scenario] = [] if args.scenario is None else [args.scenario]  # [] refused
    # The widest crab angle whose footholds the camera sees (cover.py): beyond it guidance
    # turns the body toward the walking direction ("look where you walk").
    turn = Turning.of(cfg)
    node.details["crab_covered_deg"] = round(math.degrees(turn.covered), 1)
    # control/feet of the tick before, and the planner takes this command a tick later
    step_ends = StepEnds(2.0 * cfg.control_period_s)
    cores: list[Guidance | None] = [None]  # the core of the last tick

    def new_guidance() -> Guidance:
        core = Guidance(
            cfg.guidance,
            max_fix_gap_s=cfg.timing.max_age_lps_s,
            script=scenario[0] if scenario else None,
            turn=turn,
        )
        if missions:
            core.set_mission(*missions[-1])
        return core

    guidance = node.per_epoch(new_guidance)

    def not_ready(what: str) -> bool:
        if following(mode.fresh(node.bus_time)):
            return False
        node.counters.add("refused_not_ready")
        node.log.warning("%s refused: the robot is %s, not ready", what, mode.latest.state)
        return True

    def on_mission(msg: Mission, _tick: Tick) -> None:
        if not_ready("mission"):
            return
        final = float(msg.final_heading[0]) if len(msg.final_heading) else None
        missions[:] = [(msg.waypoints, final)]
        guidance.current.set_mission(msg.waypoints, final)

    def on_operator(msg: OperatorCommand, _tick: Tick) -> None:
        """stop, disarm and estop end the script, mission or jog (the robot halts in place);
        a fresh walk starts a jog (a stale one is refused: it would start the robot late)."""
        action = OperatorAction(msg.action)
        if action is OperatorAction.ARM:
            return
        if action is OperatorAction.WALK:
            if too_old(action, msg.stamp, node.bus_time, cfg.lifecycle.max_age_operator_s):
                node.counters.add("operator_refused")
                return
            if not_ready("walk"):
                return
            missions.clear()
            scenario.clear()
            guidance.current.jog(msg.speed, msg.crab, msg.yaw_rate)
        else:
            missions.clear()
            scenario.clear()
            guidance.current.stop()
        node.counters.add(f"operator:{action.value}")

    def count_crab_turn(motion: MotionCommand) -> None:
        node.counters.add("crab_turns")
        node.log.info(
            "crab angle beyond the camera's %.0f deg: turning the body toward the walking "
            "direction (kept in the world) before walking on; now %.0f deg",
            math.degrees(turn.covered),
            math.degrees(motion.crab),
        )

    def refuse_scenario() -> None:
        """Drop the scenario for good; a `mission` message's mission restarts from here."""
        scenario.clear()
        node.details["script"] = REFUSED
        node.log.warning(
            "scenario %r refused: the clock is the hardware gateway's; standing still "
            "(start guidance with --script-on-hardware to run it on the robot)",
            args.scenario.name,
        )
        guidance.renew()

    def on_tick(tick: Tick) -> list[Message]:
        if scenario and script_refused(node.alive, args.script_on_hardware):
            refuse_scenario()  # before this tick's command: not one scripted tick on hardware
        core = guidance.current
        # Not on a core's first tick (an epoch's first): the planner's control/feet of the tick
        # before waits for this node's control/motion of that tick, which there is none of.
        first, cores[:] = core is not cores[0], [core]
        before = core.crab_guard.turns
        step_end = True if first else step_ends.update(tick[feet])
        motion, progress, track = core.update(tick.clock.stamp, tick[lps], tick[imu], step_end)
        node.state = progress.state
        if core.crab_guard.turns > before:
            count_crab_turn(motion)
        # the ground track of a mission, once at its start
        return [motion, progress] if track is None else [motion, progress, track]

    return Service(
        outputs=["control/motion", "guidance/progress", "guidance/mission"],
        tick=on_tick,
        on={mission: on_mission, operator: on_operator},
    )


def main() -> int:
    return service_main("guidance", "Guidance controller (paper sec. 3.3).", build, add_args)
