"""The foot trajectory planner core: gait state machine, strides, swings, footholds, heights.

Pure (numpy, no I/O): `advance` once per control tick with the inputs of that tick, optionally
`apply_heights` with the height service's reply, then `output` for the foot targets.

Frames. Foot x, y are in the body frame. Heights (z) are kept in the plan frame, the frame
of the legged odometry that the legs tilt the body against (`heights`, plan frame):
`ground[i]` is the z of leg i's support (its foot tip on the terrain) and `body` the z of
the body origin; a foot's z in the published targets is its z minus the body z. The
published pose estimate adds the LPS z offset (`estimator`).

One step (s = step progress, 0 -> 1 at ds/dt = 2f):

    s = 0   the other tripod just touched down. `_forecast` runs the step ahead as
            `advance` will (speed ramp toward the current command, step rate, support
            motion): it gives the support feet and the twist at the coming touchdown. Swing
            legs get their touchdown points for that twist (`stride_points`), a swing path
            with unknown heights (`plan_swing`) and a foothold request (eqs. 6-10,
            `predict_footholds`, from the forecast support feet); the height reply, if any,
            replaces the plan (before anything of it was published) or re-solves the rest.
            Decision: forecast rather than the paper's constant speed, so that the first
            step from standing (and every step of a ramp) lands where it was predicted;
            exact as long as the command holds
    0..1    support feet slide (`support_motion`), swing feet follow their paths, the body
            height moves toward its target (`heights.BodyHeight`)

Swing frame (decision). A swing path is planned in the ground frame of its step: the body
frame at lift-off, carried along with the ground by the same support motion as the stance
feet. The paper's zero velocity at the start and end of the swing then holds relative to the
ground: the foot leaves and meets the ground at rest instead of dragging along it while it
is barely lifted (in the body frame it would move at the body's speed over the ground at
lift-off and touchdown; in pybullet that slip cost a third of the walked distance).

    body frame at s:   foot = G(s) q(s)      q: eq. 5 in the ground frame of the step
                                             G(s): ground frame -> body frame, G(0) = I
    s = 1   touchdown: the swing feet become support feet; their world positions are
            recomputed from the pose estimate (drift correction); the next step begins

Stop (decision). A zero or stale command halts quickly (gait.halt_decel_mps2, 0.05 s from
0.1 m/s) and then freezes the gait where it is instead of finishing the stride: guidance
stops on a stale LPS fix, and a robot that does not know where it is should not walk on.
Frozen, the support tripod carries the body (statically stable: the body centre is well
inside its triangle) and nothing moves; when the command returns the step goes on from where
it stopped, so a short dropout costs no steps. Only a zero command that lasts
gait.halt_hold_s (the mission is done) settles the robot on six feet at neutral.

A step boundary inside a tick splits the tick, so the motion is exact (ds <= 1 per tick:
max_step_frequency_hz <= 5 Hz and control_rate_hz >= 10 Hz in the config schema).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from services.planner.estimator import (
    LPS_Z_TAU_S,
    PoseEstimator,
    StandingFixes,
    filter_gain,
)
from services.planner.footholds import frame_feet, predict_footholds
from services.planner.gait import (
    foot_speeds,
    limited_twist,
    ramp_twist,
    reachable_twist,
    step_frequency,
    support_tripod,
    swing_tripod,
    yaw_acceleration,
)
from services.planner.heights import (
    BodyHeight,
    StepHeights,
    body_height_target,
    foot_height_from_terrain,
    plan_z_row,
    step_heights,
)
from services.planner.plane import to_body, to_world
from services.planner.reach import ReachCeiling
from services.planner.stride import stride_points, support_motion
from services.planner.swing import SwingPath, plan_swing
from shared.config import RobotConfig
from shared.geometry import N_LEGS, clamp_tilt, neutral_feet
from shared.messages import HeightReply, Imu, LpsFix, MotionCommand
from shared.timestep import clamp_dt

ZERO_COMMAND = 1e-6  # |speed| (m/s) and |yaw rate| (rad/s) below this are a zero command
GROUND_REF = np.array([[0.0, 0.0], [1.0, 0.0]])  # origin and x axis of a step's ground frame
FINAL_STEPS = 2  # after the last swing of a stop: one step per tripod back to neutral
LATE_REPLY_S = 0.25  # a height reply later in the swing is dropped: too little swing is left
#                      to change its heights smoothly (the leg keeps its last support height)
STAMP_EPS = 1e-6


class PlannerState(enum.Enum):
    """Gait state, published as FootTargets.state."""

    INITIALISING = "initialising"  # no pose yet (waits for the valid LPS fixes it averages,
    #                                see FootPlanner, and an IMU yaw): feet down at neutral,
    #                                commands ignored
    STANDING = "standing"  # all six feet down and still; a non-zero command starts walking
    WALKING = "walking"  # tripod gait following the (ramped) non-zero command
    HALTING = "halting"  # zero or stale command: the speed ramps down at gait.halt_decel_mps2
    #                      while the gait goes on; at zero speed HALTED
    HALTED = "halted"  # the gait frozen with the feet where they are: the support tripod holds
    #                    the body (statically stable), the swing tripod waits in the air; a
    #                    non-zero command resumes the step where it stopped; after
    #                    gait.halt_hold_s of zero command STOPPING
    STOPPING = "stopping"  # the swing in progress ends, then each tripod makes one more step
    #                        to neutral (at zero speed), then STANDING


@dataclass(frozen=True)
class FootholdRequest:
    """The footholds of a swing that starts now (Footholds message contents)."""

    stamp: float
    step_index: int
    legs: np.ndarray  # (n,) swing leg ids
    world_xy: np.ndarray  # (n, 2) predicted footholds (eqs. 6-10)
    support_legs: np.ndarray  # (m,) support leg ids
    support_world: np.ndarray  # (m, 3) estimate frame
    support_body: np.ndarray  # (m, 3) body frame, now
    body_pose: np.ndarray  # (4,) x y z yaw estimate, now
    body_z: float  # planner-frame body z, now (to read the reply's world heights)
    plan_z: np.ndarray  # (3,) level-frame offset -> plan z, now (`heights.plan_z_row`)


@dataclass(frozen=True)
class PlannerOutput:
    """One tick's foot targets (FootTargets message contents)."""

    feet: np.ndarray  # (6, 3) body frame
    swing: np.ndarray  # (6,) bool
    body_pose: np.ndarray  # (4,) x y z yaw; zeros while initialising
    phase: float  # stride phase in [0, 1): 0 = tripod A lifts off, 0.5 = tripod B lifts off
    step_frequency_hz: float  # stride frequency, 0 while standing
    step_index: int  # the step in progress (or the last one), counted from 1
    state: PlannerState


def valid_heights(reply: HeightReply) -> dict[int, float]:
    """Leg id -> terrain world z of the valid entries; a reply whose arrays differ in length
    says nothing (all unknown)."""
    rows = (reply.legs, reply.height, reply.valid)
    if len({len(r) for r in rows}) != 1:
        return {}
    return {int(leg): float(h) for leg, h, ok in zip(*rows, strict=True) if ok}


def frame_pose(ref: np.ndarray) -> np.ndarray:
    """Planar pose (x, y, yaw) of a frame given by its origin and x-axis point `ref` (2, 2)."""
    d = ref[1] - ref[0]
    return np.array([ref[0, 0], ref[0, 1], np.arctan2(d[1], d[0])])


def _moving(twist: np.ndarray) -> bool:
    """A non-zero command (see ZERO_COMMAND)."""
    return bool(np.any(np.abs(twist) > ZERO_COMMAND))


def _idx(legs: object) -> np.ndarray:
    """Leg ids 1..6 -> array indices."""
    return np.asarray(list(legs), dtype=int) - 1


class FootPlanner:
    """See the module docstring."""

    def __init__(self, cfg: RobotConfig, initial_average_s: float = 0.0) -> None:
        """`initial_average_s`: the first pose is the mean of the LPS fixes over this long
        (estimator.StandingFixes; 0: the first fix)."""
        self.cfg = cfg
        self.gait = cfg.gait
        neutral = neutral_feet(cfg)
        self.neutral_xy = neutral[:, :2]
        self._yaw_accel = yaw_acceleration(cfg.gait.accel_mps2, self.neutral_xy)
        self._yaw_decel = yaw_acceleration(cfg.gait.halt_decel_mps2, self.neutral_xy)
        tau = cfg.guidance.lps_filter_tau_s
        self._k_lps = filter_gain(1.0 / cfg.timing.lps_rate_hz, tau)
        self._k_imu = filter_gain(cfg.control_period_s, tau)
        self._k_lps_z = filter_gain(1.0 / cfg.timing.lps_rate_hz, LPS_Z_TAU_S)
        self.estimator = PoseEstimator()
        self._first_fixes = StandingFixes(initial_average_s)
        self.state = PlannerState.INITIALISING
        self.feet_xy = self.neutral_xy.copy()
        self.ground = neutral[:, 2].copy()  # planner world z of each leg's support
        self.body = BodyHeight(0.0, 0.0)
        self.twist = np.zeros(3)  # ramped (vx, vy, omega), body frame
        self._target = np.zeros(3)  # the limited command it ramps toward
        self._dt = cfg.control_period_s
        self.frequency = 0.0
        self.step_index = 0
        self.s = 0.0
        self.paths: dict[int, SwingPath] = {}  # swing leg id -> path; empty = all feet down
        self.ground_ref = GROUND_REF.copy()  # the step's ground frame, in body coordinates
        self.heights: dict[int, StepHeights] = {}
        self.final_steps: int | None = None
        self._halted_at: float | None = None  # stamp at which the gait froze
        self.request: FootholdRequest | None = None
        self.unknown_heights = 0
        self.late_replies = 0
        self._heights_applied = False
        self._published = False
        self._last_fix = -np.inf
        self._tilt = (0.0, 0.0)  # the tilt command in force (rad)
        self.swing_shift = np.zeros(N_LEGS)  # tilt taken over by a swinging foot (m)
        # m, least body height over the highest support foot (heights.body_height_target)
        self.apex_room = ReachCeiling.of(cfg).apex_room(neutral, cfg.gait.step_height_m)

    # --- per tick -----------------------------------------------------------------------

    def advance(
        self,
        stamp: float,
        dt: float,
        command: MotionCommand | None,
        lps: LpsFix | None,
        imu: Imu | None,
        tilt: tuple[float, float] | None = None,
    ) -> FootholdRequest | None:
        """Advance one tick; returns the foothold request when a swing starts. `command`
        None (stale) is a zero command; `lps`/`imu` None means none fresh; `tilt` is the
        (roll, pitch) command the legs apply (rad, clamped as they clamp it), None when there is
        none. `dt` comes from
        the bus: clamped (`clamp_dt`) before anything integrates over it."""
        dt = clamp_dt(self.cfg, dt)
        self._tilt = clamp_tilt(self.cfg, *tilt)[:2] if tilt is not None else (0.0, 0.0)
        if self.state is PlannerState.INITIALISING:
            if lps is None or not lps.valid or imu is None or not self._initialise(lps, imu):
                return None
            lps = imu = None  # used up: they describe the pose before this tick's motion
        target = (
            reachable_twist(
                limited_twist(command.speed, command.crab, command.yaw_rate, self.gait),
                self.neutral_xy,
                self.gait,
            )
            if command is not None
            else np.zeros(3)
        )
        self._target, self._dt = target, dt
        self.twist = self._ramped(self.twist)
        self._update_state(stamp, target)
        self.frequency = self._frequency(self.twist)
        request = None
        if self.state not in (PlannerState.STANDING, PlannerState.HALTED):
            if not self.paths:
                request = self._begin_step(stamp, dt)
            request = self._advance_gait(stamp, dt) or request
        self._take_over_tilt(dt)
        self._correct(lps, imu)
        return request

    def apply_heights(self, reply: HeightReply) -> bool:
        """Use the height reply of the current swing (sec. 3.1.3); False if it is not for
        this swing, a repeat, or too late."""
        req = self.request
        if (
            req is None
            or self._heights_applied
            or reply.step_index != req.step_index
            or reply.stamp < req.stamp - STAMP_EPS
        ):
            return False
        self._heights_applied = True
        if self._published and self.s > LATE_REPLY_S:
            self.late_replies += 1
            return False
        terrain = valid_heights(reply)
        for k, leg in enumerate(int(x) for x in req.legs):
            z = (
                foot_height_from_terrain(
                    terrain[leg], req.world_xy[k], req.body_pose, req.body_z, req.plan_z
                )
                if leg in terrain
                else None
            )
            h = step_heights(self.heights[leg].lift_z, z, self.gait)
            self.heights[leg] = h
            path = self.paths[leg]
            self.paths[leg] = (
                path.resolved(self.s, h.end_z, h.apex_z)
                if self._published
                else self._plan(leg, path.at(1.0)[:2], h)
            )
        target = self._body_target()
        self.body = (
            self.body.retargeted(self.s, target) if self._published else self.body.replanned(target)
        )
        return True

    def output(self) -> PlannerOutput:
        """The foot targets of this tick."""
        self._published = True
        walking = self.state in (PlannerState.WALKING, PlannerState.HALTING, PlannerState.STOPPING)
        pose = np.zeros(4) if self.state is PlannerState.INITIALISING else self._pose()
        return PlannerOutput(
            feet=self._feet_body(),
            swing=self._swing_mask(),
            body_pose=pose,
            phase=self._phase(),
            step_frequency_hz=self.frequency if walking else 0.0,
            step_index=self.step_index,
            state=self.state,
        )

    def details(self) -> dict[str, object]:
        """For the node's status message."""
        return {
            "gait_state": self.state.value,
            "step_index": self.step_index,
            "step_frequency_hz": round(self.frequency, 3),
            "unknown_heights": self.unknown_heights,
            "late_height_replies": self.late_replies,
        }

    # --- state machine ------------------------------------------------------------------

    def _initialise(self, lps: LpsFix, imu: Imu) -> bool:
        """Stand while the first fixes are averaged (`StandingFixes`); True when the pose is
        set from their mean and the IMU yaw."""
        if not self._first_fixes.add(lps):
            return False
        x, y, z = (float(c) for c in self._first_fixes.mean)
        self.body = BodyHeight(z, z)
        self.ground = z - self.gait.body_height_m + np.zeros(N_LEGS)
        self.feet_xy = self.neutral_xy.copy()
        self.estimator.initialise(np.array([x, y, imu.yaw]), self.feet_xy)
        self._last_fix = lps.stamp
        self.state = PlannerState.STANDING
        return True

    def _update_state(self, stamp: float, target: np.ndarray) -> None:
        """The transitions of `PlannerState` (see there)."""
        if _moving(target):
            self.state = PlannerState.WALKING
            self.final_steps = self._halted_at = None
            return
        if self.state is PlannerState.WALKING:
            self.state = PlannerState.HALTING
        if self.state is PlannerState.HALTING and not np.any(self.twist):
            self.state, self._halted_at = PlannerState.HALTED, stamp
        if (
            self.state is PlannerState.HALTED
            and stamp - self._halted_at >= self.gait.halt_hold_s - STAMP_EPS
        ):
            self.state, self.final_steps = PlannerState.STOPPING, FINAL_STEPS

    def _advance_gait(self, stamp: float, dt: float) -> FootholdRequest | None:
        rate = 2.0 * self.frequency
        if self.s + rate * dt < 1.0:  # the same test as in _forecast
            self._support(dt)
            self.s += rate * dt
            return None
        dt_end = (1.0 - self.s) / rate
        self._support(dt_end)
        self.s = 1.0
        self._end_step()
        if self.state is PlannerState.STANDING:
            return None
        request = self._begin_step(stamp, dt - dt_end)
        self._support(dt - dt_end)
        self.s = rate * (dt - dt_end)
        return request

    def _forecast(self, points: np.ndarray, first_dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Support feet `points` (body frame) and the twist at the end of the step that
        starts now, with `first_dt` left of this tick, if the command stays as it is: the
        ticks replayed exactly as `advance` will run them."""
        twist, s, h = self.twist, 0.0, first_dt
        while True:
            rate = 2.0 * self._frequency(twist)
            if s + rate * h >= 1.0:
                return support_motion(points, twist[:2], twist[2], (1.0 - s) / rate), twist
            points = support_motion(points, twist[:2], twist[2], h)
            s += rate * h
            twist, h = self._ramped(twist), self._dt

    def _begin_step(self, stamp: float, first_dt: float) -> FootholdRequest:
        self.step_index += 1
        swing, support = swing_tripod(self.step_index), support_tripod(self.step_index)
        si, pi = _idx(swing), _idx(support)
        moved, at_touchdown = self._forecast(np.vstack([self.feet_xy[pi], GROUND_REF]), first_dt)
        end_support, ground_at_touchdown = moved[: len(pi)], moved[len(pi) :]
        t_support = 0.5 / self._frequency(at_touchdown)  # the support that starts then
        touchdown = stride_points(
            self.neutral_xy[si], at_touchdown[:2], at_touchdown[2], t_support
        )[0]
        touchdown_ground = to_body(frame_pose(ground_at_touchdown), touchdown)
        self.ground_ref = GROUND_REF.copy()
        for k, leg in enumerate(swing):
            h = step_heights(self.ground[leg - 1], None, self.gait)
            self.heights[leg] = h
            self.paths[leg] = self._plan(leg, touchdown_ground[k], h)
        self.s = 0.0
        self.body = self.body.retargeted(0.0, self._body_target())
        feet = self._feet_body()
        pose = self._pose()
        origin, axis = frame_feet(support)
        o, a = support.index(origin), support.index(axis)
        world = self.estimator.world_xy
        self.request = FootholdRequest(
            stamp=stamp,
            step_index=self.step_index,
            legs=np.array(swing),
            world_xy=predict_footholds(
                end_support[o], end_support[a], world[origin - 1], world[axis - 1], touchdown
            ),
            support_legs=np.array(support),
            support_world=np.column_stack([world[pi], self.ground[pi] + self.estimator.z_offset]),
            support_body=feet[pi],
            body_pose=pose,
            body_z=self.body.at(0.0),
            plan_z=plan_z_row(self._tilt),
        )
        self._heights_applied = False
        self._published = False
        return self.request

    def _end_step(self) -> None:
        legs = _idx(self.paths)
        pose = self._pose()  # from the old support, at the touchdown instant
        frame = frame_pose(self.ground_ref)
        for leg, path in self.paths.items():
            end = path.at(1.0)
            self.feet_xy[leg - 1] = to_world(frame, end[:2])
            self.ground[leg - 1] = end[2] + self.swing_shift[leg - 1]
        self.swing_shift[:] = 0.0
        self.unknown_heights += sum(not h.known for h in self.heights.values())
        self.paths, self.heights, self.request = {}, {}, None
        self.body = self.body.settled()
        self.estimator.place(legs, self._feet_body(), pose)
        self.s = 0.0
        if self.final_steps == 0:
            self.state, self.final_steps = PlannerState.STANDING, None
        elif self.final_steps is not None:
            self.final_steps -= 1

    # --- helpers ------------------------------------------------------------------------

    def _plan(self, leg: int, touchdown_xy: np.ndarray, h: StepHeights) -> SwingPath:
        return plan_swing(
            self.feet_xy[leg - 1],
            touchdown_xy,
            lift_z=h.lift_z,
            start_z=h.start_z,
            apex_z=h.apex_z,
            end_z=h.end_z,
        )

    def _ramped(self, twist: np.ndarray) -> np.ndarray:
        """One tick of the speed ramp toward the current target: gentle towards a non-zero
        command, quick towards a zero one (a halt: the robot does not walk on blind)."""
        if _moving(self._target):
            return ramp_twist(twist, self._target, self._dt, self.gait.accel_mps2, self._yaw_accel)
        return ramp_twist(twist, self._target, self._dt, self.gait.halt_decel_mps2, self._yaw_decel)

    def _frequency(self, twist: np.ndarray) -> float:
        fastest = float(np.max(foot_speeds(twist, self.neutral_xy)))
        return step_frequency(fastest, self.gait)[0]

    def _support(self, dt: float) -> None:
        pi = np.flatnonzero(~self._swing_mask())
        self.feet_xy[pi] = support_motion(self.feet_xy[pi], self.twist[:2], self.twist[2], dt)
        self.ground_ref = support_motion(self.ground_ref, self.twist[:2], self.twist[2], dt)

    def _body_target(self) -> float:
        z = self.ground.copy()
        for leg, h in self.heights.items():
            z[leg - 1] = h.end_z
        return body_height_target(z, self.gait, self.apex_room)

    def _swing_mask(self) -> np.ndarray:
        mask = np.zeros(N_LEGS, dtype=bool)
        mask[_idx(self.paths)] = True
        return mask

    def _feet_body(self) -> np.ndarray:
        feet = np.column_stack([self.feet_xy, self.ground])
        frame = frame_pose(self.ground_ref)
        for leg, path in self.paths.items():
            q = path.at(self.s)
            feet[leg - 1] = (*to_world(frame, q[:2]), q[2] + self.swing_shift[leg - 1])
        feet[:, 2] -= self.body.at(self.s)
        return feet

    def _pose(self) -> np.ndarray:
        return self.estimator.pose(self._feet_body(), ~self._swing_mask(), self.ground)

    def _phase(self) -> float:
        step = self.step_index if self.paths else self.step_index + 1
        return ((step + 1) % 2 + (self.s if self.paths else 0.0)) / 2.0

    def _take_over_tilt(self, dt: float) -> None:
        """Move a share of the tilt command in force into the foot heights (gait.
        tilt_takeover_per_s): the legs' offsets (`tilt_feet`) grow by that share, the tilt
        controller sees the body tip by as much and unwinds it. So the plan frame returns to
        level (a robot started on a side slope learns the slope) and the tilt command to
        zero instead of wandering with every landing error. Swinging feet keep their share
        apart (`swing_shift`) until they land."""
        if self.state is PlannerState.INITIALISING:
            return
        share = self.gait.tilt_takeover_per_s * dt
        feet = self._feet_body()
        dz = share * (feet[:, 0] * np.sin(self._tilt[1]) - feet[:, 1] * np.sin(self._tilt[0]))
        swing = self._swing_mask()
        self.ground[~swing] += dz[~swing]
        self.swing_shift[swing] += dz[swing]

    def _correct(self, lps: LpsFix | None, imu: Imu | None) -> None:
        if imu is not None:
            self.estimator.correct_yaw(self._pose(), imu.yaw, self._k_imu)
        if lps is not None and lps.valid and lps.stamp > self._last_fix:
            self._last_fix = lps.stamp
            self.estimator.correct_lps(self._pose(), lps.position, self._k_lps, self._k_lps_z)
