"""Guidance controller core (paper sec. 3.3): pure numpy, no I/O; bus messages in and out.

World ENU, headings counter-clockwise from world +x (like the IMU yaw). A mission is a list of
world waypoints; the ground track is the straight line between consecutive track points. The
first-track rule, the waypoint switch and the course law: README.md; decisions:
docs/decisions.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from services.guidance.cover import covered_crab
from shared.config import GuidanceGains, RobotConfig
from shared.geometry import neutral_feet, wrap_angle
from shared.messages import FootTargets, GuidanceProgress, Imu, LpsFix, Mission, MotionCommand
from shared.scenario import Scenario

AT_WAYPOINT_M = 0.05  # m: half a step and 10 LPS noise sigmas: the robot is there


@dataclass(frozen=True)
class TrackErrors:
    in_track: float  # m along the track from its source point (the robot's projection)
    cross_track: float  # m, signed: positive = left of the track (seen along it)
    length: float  # m, source to destination
    heading: float  # rad, track direction


def track_errors(source: np.ndarray, dest: np.ndarray, position: np.ndarray) -> TrackErrors:
    """In-track distance and signed cross-track error of world `position` (2,) m on the ground
    track `source` -> `dest` (world, m; sec. 3.3, Fig. 8). Needs source != dest."""
    d = dest - source
    length = float(np.hypot(*d))
    ux, uy = d / length
    rx, ry = position - source
    return TrackErrors(
        in_track=float(ux * rx + uy * ry),
        cross_track=float(ux * ry - uy * rx),  # z of u x r: positive when r is left of u
        length=length,
        heading=math.atan2(uy, ux),
    )


def course_command(errors: TrackErrors, gains: GuidanceGains) -> float:
    """Desired course (rad, world; sec. 3.3): track heading - clip(k_cross_track y,
    +-max_intercept_deg) for the cross-track error y (m); left of the track it steers right."""
    limit = math.radians(gains.max_intercept_deg)
    correction = float(np.clip(gains.k_cross_track * errors.cross_track, -limit, limit))
    return float(wrap_angle(errors.heading - correction))


def approach_speed(remaining_m: float, gains: GuidanceGains) -> float:
    """Speed (m/s): cruise, reduced linearly within slow_radius_m of the last waypoint
    (`remaining_m` along its track, m) but not below min_speed_mps, so the robot arrives."""
    if remaining_m >= gains.slow_radius_m:
        return gains.cruise_speed_mps
    scaled = gains.cruise_speed_mps * max(remaining_m, 0.0) / gains.slow_radius_m
    return min(gains.cruise_speed_mps, max(gains.min_speed_mps, scaled))


def cone_yaw(course: float, wanted_yaw: float, aim: float) -> float:
    """The body yaw (rad) nearest `wanted_yaw` (rad) from which `course` (rad, world) is a
    crab angle within +-`aim` (rad): where the camera sees the footholds (cover.py)."""
    return float(wrap_angle(course - np.clip(wrap_angle(course - wanted_yaw), -aim, aim)))


def walk_command(
    course: float, yaw: float, yaw_hold: float, gains: GuidanceGains, turn: Turning
) -> tuple[float, float, float]:
    """(crab rad, yaw_rate rad/s, heading error rad) that walk the body at `yaw` (rad) along
    `course` (rad, world): crab mode holds `yaw_hold`, turn mode (the paper's) turns to face
    the course, either within the camera's cone (`cone_yaw`); the crab angle is the course
    relative to `yaw`, the heading error the yaw wanted less `yaw`."""
    wanted = yaw_hold if gains.walk_mode == "crab" else course
    target = cone_yaw(course, wanted, turn.aim)
    return float(wrap_angle(course - yaw)), turn.rate(target, yaw), float(wrap_angle(target - yaw))


@dataclass(frozen=True)
class Turning:
    """How guidance turns the body (from the config and the camera's cover, once)."""

    k_heading: float  # 1/s, yaw rate per rad of heading error
    max_yaw_rate: float  # rad/s
    covered: float  # rad, the widest crab angle whose footholds the camera sees (cover.py)
    in_place: float  # rad, a heading error beyond this: stop and turn in place
    tolerance: float  # rad, turning in place ends within this of the heading wanted
    step_turn: float  # rad, S_s / R: one full step of a turn in place (R: the farthest foot)
    min_frequency: float  # Hz, gait.min_step_frequency_hz: the slowest stride
    accel: float  # m/s^2, gait.accel_mps2: the planner's speed ramp (a stop to turn, too)

    @classmethod
    def of(cls, cfg: RobotConfig) -> Turning:
        neutral = neutral_feet(cfg)
        farthest = float(np.max(np.hypot(neutral[:, 0], neutral[:, 1])))
        return cls(
            k_heading=cfg.guidance.k_heading,
            max_yaw_rate=math.radians(cfg.gait.max_yaw_rate_dps),
            covered=covered_crab(neutral, cfg.gait.step_size_m, cfg.camera),
            in_place=math.radians(cfg.guidance.turn_in_place_deg),
            tolerance=math.radians(cfg.guidance.heading_tolerance_deg),
            step_turn=cfg.gait.step_size_m / farthest,
            min_frequency=cfg.gait.min_step_frequency_hz,
            accel=cfg.gait.accel_mps2,
        )

    @property
    def aim(self) -> float:
        """rad, the widest crab angle guidance steers to: the cover less the tolerance."""
        return max(self.covered - self.tolerance, 0.0)

    def rate(self, target: float, yaw: float, feedforward: float = 0.0) -> float:
        """Yaw rate (rad/s) toward `target` from `yaw` (rad): k_heading per rad of error plus
        `feedforward` (rad/s), within +-max_yaw_rate."""
        rate = feedforward + self.k_heading * float(wrap_angle(target - yaw))
        return float(np.clip(rate, -self.max_yaw_rate, self.max_yaw_rate))

    def step_rate(self, error: float) -> float:
        """Yaw rate (rad/s) of one planner step of a turn in place by `error` (rad). Eq. 1 for
        the farthest foot (radius R): at a rate w with f = w R / (2 S_s) within the clamp a step
        lasts 1 / (2 f) and turns S_s / R whatever w; so the fastest rate while the error is
        that large, else one step at f_min that turns exactly the rest: w = 2 f_min error."""
        if abs(error) >= self.step_turn:
            return math.copysign(self.max_yaw_rate, error)
        return 2.0 * self.min_frequency * error


class InPlaceTurn:
    """Turning in place, one planner step at a time: the planner plans each step for the
    command at its start, so the yaw rate is chosen at a step's end (`Turning.step_rate`) and
    held through the step, and the walk resumes at a step's end too, with a step planned for
    it. Starts at a heading error beyond `in_place` or a crab angle beyond the cover; ends
    at a step's end within `tolerance`."""

    def __init__(self, turn: Turning) -> None:
        self._turn = turn
        self._rate: float | None = None  # rad/s, held for this step; None: not turning

    @property
    def active(self) -> bool:
        return self._rate is not None

    def start(self, error: float) -> None:
        """Turn in place by `error` (rad) from now, whatever the error."""
        self._rate = self._turn.step_rate(error)

    def update(self, error: float, crab: float, step_end: bool) -> float | None:
        """The yaw rate (rad/s) to turn in place at this tick, or None (walk), for the heading
        error (rad, the yaw wanted less the yaw), the crab angle (rad) and whether the
        planner's step ends this tick (`StepEnds`)."""
        t = self._turn
        if self._rate is None:
            if abs(error) <= t.in_place and abs(crab) <= t.covered:
                return None
        elif not step_end:
            return self._rate
        self._rate = None if abs(error) <= t.tolerance else t.step_rate(error)
        return self._rate


class CrabGuard:
    """Script and jog commands whose crab angle leads feet beyond the camera's cover
    (`Turning.covered`): the command's world direction of travel is kept (set at its first
    tick with a yaw, turning with its yaw rate) and the body turns toward it, in place, until
    the crab angle is within the cone; then it walks (docs/architecture.md, "Look where you
    walk"). Commands within the cover pass as they are."""

    def __init__(self, turn: Turning) -> None:
        self._turn = turn
        self._in_place = InPlaceTurn(turn)
        self._command: tuple[float, float, float] | None = None  # (m/s, rad, rad/s)
        self._course: float | None = None  # rad, world direction of travel of the command
        self._stamp = 0.0  # s, when `_course` was last carried on
        self.turns = 0  # commands turned toward: the counter `crab_turns`

    def command(
        self,
        t: float,
        speed: float,
        crab: float,
        yaw_rate: float,
        yaw: float | None,
        step_end: bool = True,
    ) -> MotionCommand:
        """The MotionCommand of the command (`speed` m/s, `crab` rad, `yaw_rate` rad/s) at bus
        time `t` (s) and IMU `yaw` (rad; None: stale, then a beyond-cover command stands);
        `step_end`: as `InPlaceTurn.update`."""
        if speed < 0.0:  # backwards is forwards at crab + pi
            speed, crab = -speed, crab + math.pi
        crab = float(wrap_angle(crab))
        if (speed, crab, yaw_rate) != self._command:
            self._command, self._course = (speed, crab, yaw_rate), None
            self._in_place = InPlaceTurn(self._turn)
        if speed == 0.0 or abs(crab) <= self._turn.covered:
            return MotionCommand(stamp=t, speed=speed, crab=crab, yaw_rate=yaw_rate)
        if yaw is None:
            return still(t)
        if self._course is None:
            self._course, self._stamp = yaw + crab, t
            self.turns += 1
        self._course += yaw_rate * (t - self._stamp)
        self._stamp = t
        target = self._course - float(np.clip(crab, -self._turn.aim, self._turn.aim))
        error = float(wrap_angle(target - yaw))
        along = float(wrap_angle(self._course - yaw))
        in_place = self._in_place.update(error, along, step_end)
        if in_place is not None:
            return MotionCommand(stamp=t, speed=0.0, crab=along, yaw_rate=yaw_rate + in_place)
        return MotionCommand(
            stamp=t, speed=speed, crab=along, yaw_rate=self._turn.rate(target, yaw, yaw_rate)
        )


class StepEnds:
    """Whether the planner's step ends within the next `dt` s (from the latest control/feet:
    its phase runs two steps per stride at step_frequency_hz), said once per step; always
    when no step is going on (not walking)."""

    def __init__(self, dt: float) -> None:
        self._dt = dt
        self._said: int | None = None  # step_index of the step whose end was said

    def update(self, feet: FootTargets | None) -> bool:
        if feet is None or feet.state != "walking" or feet.step_frequency_hz <= 0.0:
            self._said = None
            return True
        progress = (2.0 * feet.phase) % 1.0  # of the step
        if (1.0 - progress) / (2.0 * feet.step_frequency_hz) > self._dt:
            return False
        said, self._said = self._said, feet.step_index
        return said != feet.step_index


def mission_tracks(start: np.ndarray, waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Track points (world, m) for a mission of `waypoints` (n, 2) started at `start` (2,),
    by the first-track rule (README.md). Returns (points (m, 2), destination (m - 1,)): track
    j runs points[j] -> points[j + 1] and ends at waypoint index destination[j]."""
    waypoints = np.asarray(waypoints, dtype=float)
    at_robot = np.hypot(*(waypoints[0] - start)) <= AT_WAYPOINT_M
    points, dest = [waypoints[0] if at_robot else np.asarray(start, dtype=float)], []
    for i, wp in enumerate(waypoints):
        if np.hypot(*(wp - points[-1])) > AT_WAYPOINT_M:
            points.append(wp)
            dest.append(i)
    return np.array(points), np.array(dest, dtype=int)


class PositionFilter:
    """First-order low-pass (time constant `tau_s`, s) of the world LPS position (m), updated
    once per new fix: alpha = 1 - exp(-dt / tau). It restarts at the fix after a gap longer
    than `max_gap_s` (s), so it never blends positions from before a dropout."""

    def __init__(self, tau_s: float, max_gap_s: float) -> None:
        self._tau = tau_s
        self._max_gap = max_gap_s
        self._stamp: float | None = None
        self.position: np.ndarray | None = None

    def update(self, stamp: float, xy: np.ndarray) -> np.ndarray:
        if self._stamp is not None and stamp <= self._stamp:
            return self.position  # the same fix again (LPS is slower than the clock)
        if self._stamp is None or stamp - self._stamp > self._max_gap or self._tau == 0.0:
            self.position = np.array(xy, dtype=float)
        else:
            alpha = 1.0 - math.exp(-(stamp - self._stamp) / self._tau)
            self.position = self.position + alpha * (np.asarray(xy) - self.position)
        self._stamp = stamp
        return self.position


class GuidanceState(Enum):
    """What guidance does this tick."""

    IDLE = "idle"  # no script and no mission: zero command
    SCRIPT = "script"  # the scenario's timed commands, as they are
    JOG = "jog"  # the operator's walk command (`hexapod walk`), as it is, until a stop
    TRACKING = "tracking"  # following the ground track to the current waypoint
    TURNING = "turning"  # mission, turning in place: the heading is off by more than
    #                      guidance.turn_in_place_deg or the crab angle beyond the camera's
    #                      cover (until within heading_tolerance_deg), or to the final heading
    STALE_STOP = "stale_stop"  # mission, but the LPS fix (older than timing.max_age_lps_s) or
    #                            the IMU yaw is stale: a zero command, the planner halts at once
    #                            and resumes the step when the fix returns
    DONE = "done"  # the last waypoint is reached: zero command that settles the robot


def still(t: float, settle: bool = False) -> MotionCommand:
    """The zero command at bus time `t` (s): stand, or halt; `settle`: the mission is done,
    the planner settles on six feet at once (MotionCommand.settle)."""
    return MotionCommand(stamp=t, speed=0.0, crab=0.0, yaw_rate=0.0, settle=settle)


def fix_xy(msg: LpsFix | None) -> tuple[float, np.ndarray] | None:
    """(stamp, world xy) of a valid fix, else None."""
    return None if msg is None or not msg.valid else (msg.stamp, msg.position[:2])


class Guidance:
    """Script mode (scenario commands) or waypoint mode (a mission), sec. 3.3."""

    def __init__(
        self,
        gains: GuidanceGains,
        max_fix_gap_s: float,
        script: Scenario | None = None,
        *,
        turn: Turning,
    ) -> None:
        """`script`: a scenario; its `commands` drive script mode, its `waypoints` (and final
        heading) are the first mission; `max_fix_gap_s` (s): LPS older than
        this is stale; `turn`: how to turn (`Turning.of` the config)."""
        self._gains = gains
        self._turn = turn
        self.crab_guard = CrabGuard(turn)
        self._filter = PositionFilter(gains.lps_filter_tau_s, max_fix_gap_s)
        self._script = script if script is not None and script.commands else None
        self._jog: tuple[float, float, float] | None = None  # (m/s, rad, rad/s)
        self._step_end = True  # this tick's `update` argument
        final = None if script is None else script.final_heading_deg
        waypoints = np.array(script.waypoints if script is not None else [])
        self.set_mission(waypoints, None if final is None else math.radians(final))

    def jog(self, speed: float, crab: float, yaw_rate: float) -> None:
        """Walk as the operator says (m/s, rad, rad/s) until `stop` or a mission."""
        self.set_mission(np.zeros((0, 2)))
        self._script, self._jog = None, (speed, crab, yaw_rate)

    def stop(self) -> None:
        """The operator's stop: no script, mission or jog any more; halt in place (IDLE)."""
        self.set_mission(np.zeros((0, 2)))
        self._script, self._jog = None, None

    def set_mission(self, waypoints: np.ndarray, final_heading: float | None = None) -> None:
        """A new mission replaces the old one (it starts at the next tick with a fix); an empty
        one cancels it (back to the script, or IDLE). `final_heading` (rad, world yaw): at the
        last waypoint, turn in place to it (within heading_tolerance_deg) before DONE."""
        self._waypoints = np.asarray(waypoints, dtype=float) if len(waypoints) else None
        self._final_heading = final_heading
        self._aligned = final_heading is None  # the final heading is reached (or none)
        self._in_place = InPlaceTurn(self._turn)
        if self._waypoints is not None:
            self._jog = None
        self._points: np.ndarray | None = None  # track points, set at mission start
        self._dest = np.zeros(0, dtype=int)
        self._track = 0
        self._yaw_hold = 0.0
        self._errors = TrackErrors(0.0, 0.0, 0.0, 0.0)
        self._speed = 0.0  # the last commanded speed (m/s): what the robot walks at now

    @property
    def done(self) -> bool:
        """The mission's last waypoint is reached."""
        return self._points is not None and self._track == len(self._dest) and self._aligned

    def update(
        self, t: float, fix: LpsFix | None, imu: Imu | None, step_end: bool = True
    ) -> tuple[MotionCommand, GuidanceProgress, Mission | None]:
        """One tick at bus time `t` (s) with this tick's fresh LPS fix and IMU sample (None:
        stale; an invalid fix is none); `step_end`: the planner's step ends within this tick
        or none is going on (`StepEnds`). Returns control/motion, guidance/progress and, on
        the tick a mission starts, its ground track (guidance/mission: the track points)."""
        self._step_end = step_end
        started = self._points is not None
        state, motion = self._decide(t, fix_xy(fix), None if imu is None else imu.yaw)
        self._speed = motion.speed
        new_track = self._points is not None and not started
        track = Mission(stamp=t, waypoints=self._points) if new_track else None
        return motion, self._progress(t, state), track

    def _decide(
        self, t: float, fix: tuple[float, np.ndarray] | None, yaw: float | None
    ) -> tuple[GuidanceState, MotionCommand]:
        """`fix` = (stamp, world xy) of a valid fix or None; `yaw` (rad) None if stale."""
        position = None if fix is None else self._filter.update(*fix)
        if self._jog is not None:
            return GuidanceState.JOG, self.crab_guard.command(t, *self._jog, yaw, self._step_end)
        if self._waypoints is None:
            return self._scripted(t, yaw)
        if self.done:
            return GuidanceState.DONE, still(t, settle=True)  # whatever the sensors say
        if position is None or yaw is None:
            return GuidanceState.STALE_STOP, still(t)
        if self._points is None:
            self._points, self._dest = mission_tracks(position, self._waypoints)
            self._yaw_hold = yaw
        return self._follow(t, position, yaw)

    def _scripted(self, t: float, yaw: float | None) -> tuple[GuidanceState, MotionCommand]:
        if self._script is None:
            return GuidanceState.IDLE, still(t)
        cmd = self._script.command_at(t)
        if cmd is None:  # before the first scripted command: stand
            return GuidanceState.SCRIPT, still(t)
        rad = math.radians
        return GuidanceState.SCRIPT, self.crab_guard.command(
            t, cmd.speed_mps, rad(cmd.crab_deg), rad(cmd.yaw_rate_dps), yaw, self._step_end
        )

    def _follow(
        self, t: float, position: np.ndarray, yaw: float
    ) -> tuple[GuidanceState, MotionCommand]:
        """Switch tracks while the in-track distance reaches the track length less the filter's
        lag tau v (README.md) and, where the robot stops to turn in place onto the next track,
        its stopping distance; then steer; turn in place where `InPlaceTurn` says, and at
        the last waypoint to the final heading."""
        lag = self._gains.lps_filter_tau_s * self._speed
        while self._track < len(self._dest):
            a, b = self._points[self._track], self._points[self._track + 1]
            self._errors = track_errors(a, b, position)
            early = lag + self._stopping_distance(self._track)
            if self._errors.in_track < self._errors.length - early:
                break
            self._track += 1
        if self._track == len(self._dest):
            return self._final_turn(t, yaw)
        course = course_command(self._errors, self._gains)
        crab, yaw_rate, error = walk_command(course, yaw, self._yaw_hold, self._gains, self._turn)
        in_place = self._in_place.update(error, crab, self._step_end)
        if in_place is not None:
            turning = MotionCommand(stamp=t, speed=0.0, crab=crab, yaw_rate=in_place)
            return GuidanceState.TURNING, turning
        speed = self._gains.cruise_speed_mps
        if self._track == len(self._dest) - 1:
            speed = approach_speed(self._errors.length - self._errors.in_track, self._gains)
        return GuidanceState.TRACKING, MotionCommand(
            stamp=t, speed=speed, crab=crab, yaw_rate=yaw_rate
        )

    def _stopping_distance(self, track: int) -> float:
        """m the robot walks on while it stops (v^2 / (2 accel), the planner's speed ramp)
        after switching from `track`, if the next one turns it in place; else 0."""
        if track + 2 >= len(self._points):
            return 0.0
        a, b, c = self._points[track : track + 3]
        turn = wrap_angle(math.atan2(*(c - b)[::-1]) - math.atan2(*(b - a)[::-1]))
        if abs(turn) <= self._turn.in_place:
            return 0.0
        return self._speed**2 / (2.0 * self._turn.accel)

    def _final_turn(self, t: float, yaw: float) -> tuple[GuidanceState, MotionCommand]:
        """At the last waypoint: turn in place to the final heading, DONE within tolerance."""
        if self._final_heading is None:
            return GuidanceState.DONE, still(t, settle=True)
        error = float(wrap_angle(self._final_heading - yaw))
        if not self._in_place.active and abs(error) > self._turn.tolerance:
            self._in_place.start(error)  # at the waypoint: any error beyond the tolerance
        rate = self._in_place.update(error, 0.0, self._step_end)
        if rate is None:
            self._aligned = True
            return GuidanceState.DONE, still(t, settle=True)
        return GuidanceState.TURNING, MotionCommand(stamp=t, speed=0.0, crab=0.0, yaw_rate=rate)

    def _progress(self, t: float, state: GuidanceState) -> GuidanceProgress:
        """The guidance/progress message of this tick."""
        total = 0 if self._waypoints is None else len(self._waypoints)
        if self._points is None:
            target = 0
        elif self._track < len(self._dest):
            target = int(self._dest[self._track])
        else:
            target = total
        return GuidanceProgress(
            stamp=t,
            leg_index=min(target, max(total - 1, 0)),
            waypoints_total=total,
            waypoints_reached=target,
            cross_track_m=self._errors.cross_track,
            in_track_m=self._errors.in_track,
            done=state is GuidanceState.DONE,
            state=state.value,
        )
