"""The foot trajectory planner core: gait state machine, strides, swings, footholds, heights.

Pure (numpy, no I/O), bus messages in and out: `advance` once per control tick with the
inputs of that tick (it returns the Footholds request when a swing starts), optionally
`apply_heights` with the height service's reply, then `targets` for the FootTargets.

State. `Step` is the plan of one step (its swing paths and heights, body height, foothold
request), a frozen record replaced whole when the step begins, takes its height reply, and
ends; `TickState` holds what moves every tick (step progress, twist, feet, ground frame);
`Mode` the gait state. Whether a reply replans a swing or re-solves the rest of it follows
from the stamps of the request and of the last targets: none of the swing went out yet, or
some did. Everything else is computed by module functions from their arguments; the
planner only keeps, to save recomputing them, values those functions give bit for bit: the
feet of the state between calls (`feet_body`), the target twist of the last command and the
last twist update (`TwistTick`), which repeat at a steady command.

Frames. Foot x, y are in the body frame. Heights (z) are kept in the plan frame, the frame
of the legged odometry that the legs tilt the body against (`heights`, plan frame):
`ground[i]` is the z of leg i's support (its foot tip on the terrain) and `body` the z of
the body origin; a foot's z in the published targets is its z minus the body z. The
published pose estimate adds the LPS z offset (`estimator`).

One step (s = step progress, 0 -> 1 at ds/dt = 2f):

    s = 0   the other tripod just touched down. `forecast` runs the step ahead as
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
it stopped, so a short dropout costs no steps. A zero command that lasts gait.halt_hold_s
settles the robot on six feet at neutral. The mission's end settles at once: guidance's zero
command with `settle` set (MotionCommand.settle, DONE) goes straight to STOPPING (the swing in
progress ends, then the final steps to neutral), not to a halt on three feet.

Hold (decision; `gait.blind_footholds: hold`, else the blind foothold is stepped on and
counted). A step whose swing foothold is blind (neither measured nor declared flat,
`heights.footing`) is not taken: its swing feet go back down where they lifted off, the body
stops at once and the gait holds (HOLDING), trying the step again every HOLD_RETRY_S while the
command is not zero; README.md, "Never step blind". Every tick's targets carry each leg's
footing, so the log says what was done.

A step boundary inside a tick splits the tick, so the motion is exact (ds <= 1 per tick:
max_step_frequency_hz <= 5 Hz and control_rate_hz >= 10 Hz in the config schema).
"""

from __future__ import annotations

import enum
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from services.planner.clearance import (
    MEMORY_RADIUS_M,
    PATH_POINTS,
    TerrainMemory,
    clear_swing,
    path_points,
    raised_by,
    uncleared,
)
from services.planner.edges import EdgeMemory, edge_shift, fill_height, probe_points, shadow_floor
from services.planner.estimator import (
    LPS_Z_TAU_S,
    PoseEstimator,
    StandingFixes,
    filter_gain,
)
from services.planner.footholds import frame_feet, predict_footholds, world_yaw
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
    declared_flat,
    foot_height_from_terrain,
    footing,
    plan_z_row,
    step_heights,
)
from services.planner.plane import rot2, to_body, to_world
from services.planner.reach import ReachCeiling
from services.planner.stride import planted_before, stride_points, support_motion
from services.planner.swing import SwingPath, plan_swing
from shared.config import Gait, RobotConfig
from shared.geometry import N_LEGS, clamp_tilt, neutral_feet
from shared.messages import (
    BLIND,
    FLAT,
    FOOTINGS,
    Footholds,
    FootTargets,
    HeightReply,
    Imu,
    LpsFix,
    MotionCommand,
    TiltCommand,
)
from shared.timestep import clamp_dt

ZERO_COMMAND = 1e-6  # |speed| (m/s) and |yaw rate| (rad/s) below this are a zero command
GROUND_REF = np.array([[0.0, 0.0], [1.0, 0.0]])  # origin and x axis of a step's ground frame
FINAL_STEPS = 2  # after the last swing of a stop: one step per tripod back to neutral
LATE_REPLY_S = 0.25  # a height reply later in the swing is dropped: too little swing is left
#                      to change its heights smoothly (the leg keeps its last support height)
STAMP_EPS = 1e-6  # s, stamps closer than this are the same instant
HOLD_BY_S = 0.1  # step progress (1) up to which a blind step is still not taken: the swing
#                  feet have barely left their lift-off points (a tick past it at the fastest
#                  step, s = 0.13: 4 mm up, h(s) S_h, and 2 mm along, g(s) S_s)
HOLD_RETRY_S = 1.0  # s, a held step is tried again after this, if the command has changed


class PlannerState(enum.Enum):
    """Gait state, published as FootTargets.state."""

    INITIALISING = "initialising"  # no pose yet (waits for the valid LPS fixes it averages,
    #                                see FootPlanner, and an IMU yaw): feet down at neutral,
    #                                commands ignored
    STANDING = "standing"  # all six feet down and still; a non-zero command starts walking
    WALKING = "walking"  # tripod gait following the (ramped) non-zero command
    HALTING = "halting"  # zero or stale command (not `settle`): the speed ramps down at
    #                      gait.halt_decel_mps2 while the gait goes on; at zero speed HALTED
    HALTED = "halted"  # the gait frozen with the feet where they are: the support tripod holds
    #                    the body (statically stable), the swing tripod waits in the air; a
    #                    non-zero command resumes the step where it stopped; after
    #                    gait.halt_hold_s of zero command STOPPING
    STOPPING = "stopping"  # after a halt, or at once on a `settle` command (the mission is
    #                        done): the speed ramps down as in HALTING, the swing in progress
    #                        ends, then each tripod makes one more step to neutral, STANDING
    HOLDING = "holding"  # a swing foothold of the step was blind (neither measured nor declared
    #                      flat, `heights.footing`): the step was not taken, all six feet stand
    #                      where they are and the body stopped at once; every HOLD_RETRY_S
    #                      a non-zero command tries the step again (what the height service
    #                      knows may have changed: a restart, new frames), a zero one is
    #                      STANDING


@dataclass(frozen=True)
class Params:
    """What the planner derives from the config, once."""

    cfg: RobotConfig
    neutral: np.ndarray  # (6, 3) m, neutral feet, body frame
    yaw_accel: float  # rad/s^2, yaw-rate ramp toward a non-zero command
    yaw_decel: float  # rad/s^2, yaw-rate ramp of a halt
    k_lps: float  # estimator gain of one LPS fix, x and y
    k_lps_z: float  # estimator gain of one LPS fix, z
    k_imu: float  # estimator gain of one IMU yaw (one per tick)
    apex_room: float  # m, least body height over the highest support foot (body_height_target)
    ceiling: ReachCeiling  # how high each foot can be lifted (a raised swing stays under it)

    @classmethod
    def of(cls, cfg: RobotConfig) -> Params:
        neutral = neutral_feet(cfg)
        gait, tau = cfg.gait, cfg.guidance.lps_filter_tau_s
        ceiling = ReachCeiling.of(cfg)
        return cls(
            cfg=cfg,
            neutral=neutral,
            yaw_accel=yaw_acceleration(gait.accel_mps2, neutral[:, :2]),
            yaw_decel=yaw_acceleration(gait.halt_decel_mps2, neutral[:, :2]),
            k_lps=filter_gain(1.0 / cfg.timing.lps_rate_hz, tau),
            k_lps_z=filter_gain(1.0 / cfg.timing.lps_rate_hz, LPS_Z_TAU_S),
            k_imu=filter_gain(cfg.control_period_s, tau),
            apex_room=ceiling.apex_room(neutral, gait.step_height_m),
            ceiling=ceiling,
        )

    @property
    def gait(self) -> Gait:
        return self.cfg.gait

    @property
    def neutral_xy(self) -> np.ndarray:
        return self.neutral[:, :2]


@dataclass(frozen=True)
class TickInputs:
    """One tick's inputs to the gait."""

    stamp: float  # s, bus time
    dt: float  # s, the period (clamped, `clamp_dt`)
    target: np.ndarray  # (vx, vy, omega) m/s, rad/s: what the speed ramps to (`target_twist`)
    tilt: tuple[float, float]  # rad, (roll, pitch) the legs apply, clamped as they clamp it


@dataclass(frozen=True)
class Mode:
    """The gait state (`PlannerState`) and what its transitions count on."""

    state: PlannerState = PlannerState.INITIALISING
    final_steps: int | None = None  # STOPPING: steps still to make after the one in progress
    halted_at: float | None = None  # s, bus time at which the gait froze (or held)

    def after_step(self) -> Mode:
        """The mode once a step has ended: a stop counts its final steps down to STANDING."""
        if self.final_steps == 0:
            return replace(self, state=PlannerState.STANDING, final_steps=None)
        if self.final_steps is not None:
            return replace(self, final_steps=self.final_steps - 1)
        return self


@dataclass(frozen=True)
class Request:
    """A swing's foothold request and what reading its height reply takes."""

    footholds: Footholds  # the control/footholds message
    flat: np.ndarray  # (k,) bool per foothold: on declared-flat ground (`heights.declared_flat`)
    body_z: float  # plan-frame body z at the request (to read the reply's world heights)
    plan_z: np.ndarray  # (3,) level-frame offset -> plan z at the request (`plan_z_row`)
    ground_end: np.ndarray  # (3,) pose (x, y, yaw) of the step's ground frame in the body
    #                         frame at the forecast touchdown (the reach check of a raise)
    replied: bool = False  # its reply was taken (applied or too late): a repeat is ignored


@dataclass(frozen=True)
class Step:
    """The step in progress (or the last one), replaced whole when it begins, when its
    height reply is applied and when it ends."""

    index: int = 0  # counted from 1; 0 before the first
    paths: Mapping[int, SwingPath] = field(default_factory=dict)  # swing leg id -> path, in
    #                                 the step's ground frame; empty: all six feet down
    heights: Mapping[int, StepHeights] = field(default_factory=dict)  # swing leg id -> heights
    footing: Mapping[int, int] = field(default_factory=dict)  # swing leg id -> FOOTINGS code
    body: BodyHeight = BodyHeight(0.0, 0.0)  # the body z over the step progress
    request: Request | None = None  # None between steps

    @cached_property
    def swing(self) -> np.ndarray:
        """(6,) True for the legs in swing (`swing_mask`), read-only."""
        mask = swing_mask(self.paths)
        mask.flags.writeable = False
        return mask


@dataclass
class TickState:
    """What moves every tick; x, y in the body frame, z in the plan frame."""

    feet_xy: np.ndarray  # (6, 2) m; a swinging foot's: its lift-off point (ground frame)
    ground: np.ndarray  # (6,) m, z of each leg's support (its foot tip on the terrain)
    s: float = 0.0  # step progress, 0 -> 1
    twist: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s, m/s, rad/s, ramped
    frequency: float = 0.0  # Hz, stride frequency of the twist
    ground_ref: np.ndarray = field(default_factory=GROUND_REF.copy)  # the step's ground frame
    swing_shift: np.ndarray = field(default_factory=lambda: np.zeros(N_LEGS))  # m, tilt taken
    #                                                   over by a swinging foot (`_take_over_tilt`)
    footing: np.ndarray = field(default_factory=lambda: np.full(N_LEGS, FLAT, np.uint8))  # per
    #                     leg, FOOTINGS code of the ground it stands on (the start: declared flat)

    def support(self, dt: float, swing: np.ndarray) -> None:
        """Carry the support feet (not `swing`) and the ground frame along for `dt` (s)."""
        pi = np.flatnonzero(~swing)
        self.feet_xy[pi] = support_motion(self.feet_xy[pi], self.twist[:2], self.twist[2], dt)
        self.ground_ref = support_motion(self.ground_ref, self.twist[:2], self.twist[2], dt)


def valid_heights(reply: HeightReply) -> dict[int, float]:
    """Leg id -> terrain world z of the valid entries; a reply whose arrays differ in length
    says nothing (all unknown)."""
    rows = (reply.legs, reply.height, reply.valid)
    if len({len(r) for r in rows}) != 1:
        return {}
    return {int(leg): float(h) for leg, h, ok in zip(*rows, strict=True) if ok}


def path_terrain(reply: HeightReply, fh: Footholds) -> dict[int, np.ndarray]:
    """Leg id -> terrain world z (m, nan = unknown) at its swing path points, in the order
    the request `fh` listed them (the first PATH_POINTS per swing leg; the probes after them
    are not on the paths); a reply that does not match says nothing."""
    legs, n = fh.path_legs, len(fh.legs) * PATH_POINTS
    if len(reply.path_height) != len(legs) or len(reply.path_valid) != len(legs):
        return {}
    z = np.where(reply.path_valid, reply.path_height, np.nan)[:n]
    return {int(leg): z[legs[:n] == leg] for leg in np.unique(legs[:n])}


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


def command_bits(command: MotionCommand | None) -> bytes | None:
    """What `target_twist` reads of a command, bit for bit (-0.0 is not 0.0); None: none."""
    if command is None:
        return None
    return struct.pack("<3d", command.speed, command.crab, command.yaw_rate)


def target_twist(command: MotionCommand | None, p: Params) -> np.ndarray:
    """The twist (vx, vy, omega) a command asks for, limited and reachable; None (stale) is a
    zero command."""
    if command is None:
        return np.zeros(3)
    limited = limited_twist(command.speed, command.crab, command.yaw_rate, p.gait)
    return reachable_twist(limited, p.neutral_xy, p.gait)


def ramped(twist: np.ndarray, target: np.ndarray, dt: float, p: Params) -> np.ndarray:
    """One tick (`dt`, s) of the speed ramp toward `target`: gentle towards a non-zero
    command, quick towards a zero one (a halt: the robot does not walk on blind)."""
    if _moving(target):
        return ramp_twist(twist, target, dt, p.gait.accel_mps2, p.yaw_accel)
    return ramp_twist(twist, target, dt, p.gait.halt_decel_mps2, p.yaw_decel)


def frequency(twist: np.ndarray, p: Params) -> float:
    """Stride frequency (Hz) of a twist: its fastest support foot's (eq. 1)."""
    return step_frequency(float(np.max(foot_speeds(twist, p.neutral_xy))), p.gait)[0]


@dataclass
class TwistTick:
    """The last tick's twist update: the `ramped` twist and its stride `frequency`, for the
    twist, target and dt it came from (bit for bit); at a steady command every tick repeats it."""

    key: bytes = b""
    twist: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s, m/s, rad/s
    frequency: float = 0.0  # Hz

    def next(self, twist: np.ndarray, inputs: TickInputs, p: Params) -> tuple[np.ndarray, float]:
        """(ramped twist, its frequency) after `twist` over the tick of `inputs`."""
        key = twist.tobytes() + inputs.target.tobytes() + struct.pack("<d", inputs.dt)
        if key != self.key:
            self.key, self.twist = key, ramped(twist, inputs.target, inputs.dt, p)
            self.frequency = frequency(self.twist, p)
        return self.twist, self.frequency


def forecast(
    points: np.ndarray, twist: np.ndarray, inputs: TickInputs, first_dt: float, p: Params
) -> tuple[np.ndarray, np.ndarray]:
    """Support feet `points` (body frame) and the twist at the end of a step that starts now,
    from `twist`, with `first_dt` (s) left of this tick, if the command stays as it is: the
    ticks replayed exactly as `FootPlanner.advance` will run them (`TwistTick`)."""
    s, h, twist_tick = 0.0, first_dt, TwistTick()
    rate = 2.0 * frequency(twist, p)
    while True:
        if s + rate * h >= 1.0:
            return support_motion(points, twist[:2], twist[2], (1.0 - s) / rate), twist
        points = support_motion(points, twist[:2], twist[2], h)
        s += rate * h
        twist, f = twist_tick.next(twist, inputs, p)
        rate, h = 2.0 * f, inputs.dt


def next_mode(
    mode: Mode, stamp: float, target: np.ndarray, twist: np.ndarray, gait: Gait, settle: bool
) -> Mode:
    """The transitions of `PlannerState` (see there) at bus time `stamp` (s), for the
    command's `target` twist, the ramped `twist`, and whether a zero command is to `settle`
    (the mission is done: no halt)."""
    if _moving(target):
        return Mode(PlannerState.WALKING)
    if mode.state is PlannerState.HOLDING:
        return Mode(PlannerState.STANDING)
    if settle and mode.state in (PlannerState.WALKING, PlannerState.HALTING, PlannerState.HALTED):
        return Mode(PlannerState.STOPPING, final_steps=FINAL_STEPS)
    if mode.state is PlannerState.WALKING:
        mode = replace(mode, state=PlannerState.HALTING)
    if mode.state is PlannerState.HALTING and not np.any(twist):
        mode = replace(mode, state=PlannerState.HALTED, halted_at=stamp)
    if mode.state is PlannerState.HALTED and stamp - mode.halted_at >= gait.halt_hold_s - STAMP_EPS:
        mode = replace(mode, state=PlannerState.STOPPING, final_steps=FINAL_STEPS)
    return mode


def holding(mode: Mode, stamp: float, target: np.ndarray) -> bool:
    """The hold goes on at bus time `stamp` (s) with the command's `target` twist: for
    HOLD_RETRY_S, then any non-zero command tries the step again (a zero one ends the hold:
    `next_mode`)."""
    if mode.state is not PlannerState.HOLDING or not _moving(target):
        return False
    return stamp - mode.halted_at < HOLD_RETRY_S - STAMP_EPS


def swing_mask(paths: Mapping[int, SwingPath]) -> np.ndarray:
    """(6,) True for the legs in swing."""
    mask = np.zeros(N_LEGS, dtype=bool)
    mask[_idx(paths)] = True
    return mask


def phase(step: Step, s: float) -> float:
    """Stride phase in [0, 1): 0 = tripod A lifts off, 0.5 = tripod B lifts off."""
    swinging = bool(step.paths)
    index = step.index if swinging else step.index + 1
    return ((index + 1) % 2 + (s if swinging else 0.0)) / 2.0


def body_target(ground: np.ndarray, heights: Mapping[int, StepHeights], p: Params) -> float:
    """The body height a step heads for: over the support heights, the swing legs' at
    touchdown (`heights.body_height_target`)."""
    z = ground.copy()
    for leg, h in heights.items():
        z[leg - 1] = h.end_z
    return body_height_target(z, p.gait, p.apex_room)


def plan(lift_off_xy: np.ndarray, touchdown_xy: np.ndarray, h: StepHeights) -> SwingPath:
    """The swing path of one leg (eq. 5, `swing.plan_swing`) with its heights `h`."""
    return plan_swing(
        lift_off_xy,
        touchdown_xy,
        lift_z=h.lift_z,
        start_z=h.start_z,
        apex_z=h.apex_z,
        end_z=h.end_z,
        over_z=h.over_z,
    )


REACH_SAMPLES = 17  # step progress values at which a raised swing is checked against the reach
REACH_HALVINGS = 6  # bisection of a raise cut back to the reach: to 1/64 of it


def in_reach(
    leg: int, path: SwingPath, ground_end: np.ndarray, body: BodyHeight, p: Params
) -> bool:
    """Whether leg `leg`'s swing `path` (ground frame) stays under its reach ceiling, the ground
    frame moving from the body frame at lift-off to `ground_end` (pose, at touchdown) in
    proportion to the step progress, the body along `body`."""
    feet = np.empty((REACH_SAMPLES, 3))
    for i, s in enumerate(np.linspace(0.0, 1.0, REACH_SAMPLES)):
        q = path.at(s)
        feet[i] = (*to_world(s * ground_end, q[None, :2])[0], q[2] - body.at(s))
    return bool(np.all(p.ceiling.headroom(leg, feet) >= 0.0))


def swing_points(now: TickState, step: Step) -> dict[int, np.ndarray]:
    """Swing leg id -> (3,) its path at the step progress: x, y in the step's ground frame, z
    in the plan frame."""
    return {leg: path.at(now.s) for leg, path in step.paths.items()}


def feet_body(
    now: TickState, step: Step, points: Mapping[int, np.ndarray] | None = None
) -> np.ndarray:
    """(6, 3) foot targets, body frame: support feet where they stand, swing feet on their
    paths (ground frame of the step -> body frame), z relative to the body. `points`: the
    `swing_points` of `now` and `step`, when at hand."""
    points = swing_points(now, step) if points is None else points
    feet = np.column_stack([now.feet_xy, now.ground])
    frame = frame_pose(now.ground_ref)
    for leg, q in points.items():
        feet[leg - 1] = (*to_world(frame, q[:2]), q[2] + now.swing_shift[leg - 1])
    feet[:, 2] -= step.body.at(now.s)
    return feet


class FootPlanner:
    """See the module docstring: `Step` is the plan of the step, `TickState` what moves every
    tick, `Mode` the gait state; the module functions compute from their arguments."""

    def __init__(self, cfg: RobotConfig, initial_average_s: float = 0.0) -> None:
        """`initial_average_s`: the first pose is the mean of the LPS fixes over this long
        (estimator.StandingFixes; 0: the first fix)."""
        self.params = Params.of(cfg)
        self.estimator = PoseEstimator()
        self._first_fixes = StandingFixes(initial_average_s)
        self._last_fix = -np.inf  # s, stamp of the last LPS fix taken
        self.mode = Mode()
        self.step = Step()
        self.now = TickState(self.params.neutral_xy.copy(), self.params.neutral[:, 2].copy())
        self.landings = dict.fromkeys(FOOTINGS, 0)  # swings landed, by FOOTINGS name
        self.blind_holds = 0  # steps not taken: a swing foothold was blind
        self._start_xy = np.zeros(2)  # m, world xy of the first pose (declared-flat centre)
        self.now.footing[:] = FLAT if cfg.gait.flat_start_radius_m > 0 else BLIND
        self.raised_swings = 0  # swings raised over terrain under their path (`_cleared`)
        self.moved_footholds = 0  # footholds moved off an edge (`_edge_shifts`)
        self.remembered_heights = 0  # foothold heights from the terrain memory (`_remembered`)
        self.clearance_short = 0  # swings left short of clearance at some path point
        self.terrain = TerrainMemory()  # measured terrain of earlier replies (`_cleared`)
        self.edges = EdgeMemory()  # the jumps among earlier replies' probes (`_edge_shifts`)
        self.late_replies = 0
        self._published_at = -np.inf  # s, stamp of the last foot targets (`targets`)
        self._feet = feet_body(self.now, self.step)  # of `now` and `step` between calls:
        #                                             `advance` and `apply_heights` renew it
        self._target = (command_bits(None), target_twist(None, self.params))  # the last
        #               command's `command_bits` and its target twist
        self._twist_tick = TwistTick()

    # --- per tick -----------------------------------------------------------------------

    def advance(
        self,
        stamp: float,
        dt: float,
        command: MotionCommand | None,
        fix: LpsFix | None,
        imu: Imu | None,
        tilt: TiltCommand | None,
    ) -> Footholds | None:
        """Advance one tick; returns the foothold request (control/footholds) when a swing
        starts. `command` None (stale) is a zero command; `fix`/`imu` None means none fresh;
        `tilt` is the command the legs apply with this tick's targets (clamped as they clamp
        it), None when there is none. `dt` comes from the bus: clamped (`clamp_dt`) before
        anything integrates over it."""
        cfg = self.params.cfg
        roll, pitch = (0.0, 0.0) if tilt is None else clamp_tilt(cfg, tilt.roll, tilt.pitch)[:2]
        if self.mode.state is PlannerState.INITIALISING:
            if fix is None or not fix.valid or imu is None or not self._initialise(fix, imu):
                return None
            fix = imu = None  # used up: they describe the pose before this tick's motion
        bits = command_bits(command)
        if bits != self._target[0]:
            self._target = (bits, target_twist(command, self.params))
        held = holding(self.mode, stamp, self._target[1])
        target = np.zeros(3) if held else self._target[1]
        inputs = TickInputs(stamp, clamp_dt(cfg, dt), target, (roll, pitch))
        now = self.now
        now.twist, now.frequency = self._twist_tick.next(now.twist, inputs, self.params)
        if not held:
            settle = command is not None and command.settle  # the mission's end
            self.mode = next_mode(self.mode, stamp, target, now.twist, self.params.gait, settle)
        request = None
        if self.mode.state not in (
            PlannerState.STANDING,
            PlannerState.HALTED,
            PlannerState.HOLDING,
        ):
            if not self.step.paths:
                request = self._begin_step(inputs, inputs.dt)
            request = self._advance_gait(inputs) or request
            self._hold_unanswered(stamp)
        points = swing_points(now, self.step)  # the tilt take-over moves no swing path
        self._take_over_tilt(inputs, feet_body(now, self.step, points))
        self._feet = feet_body(now, self.step, points)
        self._correct(fix, imu)
        return request

    def apply_heights(self, reply: HeightReply) -> bool:
        """Use the height reply of the current swing (sec. 3.1.3); False if it is not for
        this swing, a repeat, or too late. Before any target of the swing went out
        (`targets`) the swing is planned anew, after that the rest of it is re-solved."""
        step = self.step
        req = step.request
        if (
            req is None
            or req.replied
            or reply.step_index != req.footholds.step_index
            or reply.stamp < req.footholds.stamp - STAMP_EPS
        ):
            return False
        started = self._published_at >= req.footholds.stamp - STAMP_EPS
        if started and self.now.s > LATE_REPLY_S:
            self.step = replace(step, request=replace(req, replied=True))
            self.late_replies += 1
            return False
        path = path_terrain(reply, req.footholds)
        terrain = self._remembered(req.footholds, valid_heights(reply))
        self._remember(req.footholds, reply)
        step = self._with_heights(step, terrain, path, started)
        self.step = self._held(step, req.footholds.stamp) if self._must_hold(step) else step
        self._feet = feet_body(self.now, self.step)
        return True

    def targets(self, stamp: float, tick: int) -> FootTargets:
        """The foot targets of this tick (control/feet)."""
        self._published_at = stamp
        state, step = self.mode.state, self.step
        walking = state in (PlannerState.WALKING, PlannerState.HALTING, PlannerState.STOPPING)
        initialising = state is PlannerState.INITIALISING
        return FootTargets(
            stamp=stamp,
            tick=tick,
            feet=self._feet.copy(),
            swing=step.swing.copy(),
            body_pose=np.zeros(4) if initialising else self._pose(step, self._feet),
            phase=phase(step, self.now.s),
            step_frequency_hz=self.now.frequency if walking else 0.0,
            step_index=step.index,
            state=state.value,
            footing=self._footing(step),
        )

    def details(self) -> dict[str, object]:
        """For the node's status message."""
        return {
            "gait_state": self.mode.state.value,
            "step_index": self.step.index,
            "step_frequency_hz": round(self.now.frequency, 3),
            "measured_landings": self.landings["measured"],
            "flat_landings": self.landings["flat"],
            "blind_landings": self.landings["blind"],
            "blind_holds": self.blind_holds,
            "raised_swings": self.raised_swings,
            "moved_footholds": self.moved_footholds,
            "remembered_heights": self.remembered_heights,
            "swing_clearance_short": self.clearance_short,
            "late_height_replies": self.late_replies,
        }

    # --- steps --------------------------------------------------------------------------

    def _initialise(self, fix: LpsFix, imu: Imu) -> bool:
        """Stand while the first fixes are averaged (`StandingFixes`); True when the pose is
        set from their mean and the IMU yaw."""
        if not self._first_fixes.add(fix):
            return False
        x, y, z = (float(c) for c in self._first_fixes.mean)
        self.step = Step(body=BodyHeight(z, z))
        self.now.ground = z - self.params.gait.body_height_m + np.zeros(N_LEGS)
        self.now.feet_xy = self.params.neutral_xy.copy()
        self.estimator.initialise(np.array([x, y, imu.yaw]), self.now.feet_xy)
        self._start_xy = np.array([x, y])
        self._last_fix = fix.stamp
        self.mode = Mode(PlannerState.STANDING)
        return True

    def _advance_gait(self, inputs: TickInputs) -> Footholds | None:
        """Step progress over the tick; a step boundary inside it splits it."""
        now, dt = self.now, inputs.dt
        rate = 2.0 * now.frequency
        if now.s + rate * dt < 1.0:  # the same test as in `forecast`
            now.support(dt, self.step.swing)
            now.s += rate * dt
            return None
        dt_end = (1.0 - now.s) / rate
        now.support(dt_end, self.step.swing)
        now.s = 1.0
        self._end_step()
        if self.mode.state is PlannerState.STANDING:
            return None
        request = self._begin_step(inputs, dt - dt_end)
        now.support(dt - dt_end, self.step.swing)
        now.s = rate * (dt - dt_end)
        return request

    def _begin_step(self, inputs: TickInputs, first_dt: float) -> Footholds:
        """Plan the step that starts now with `first_dt` (s) of the tick left: the swing legs'
        touchdown points at the forecast twist, their paths with unknown heights, and the
        foothold request (eqs. 6-10) from the forecast support feet."""
        p, now, index = self.params, self.now, self.step.index + 1
        swing, support = swing_tripod(index), support_tripod(index)
        si, pi = _idx(swing), _idx(support)
        moved, at_touchdown = forecast(
            np.vstack([now.feet_xy[pi], GROUND_REF]), now.twist, inputs, first_dt, p
        )
        end_support, ground_at_touchdown = moved[: len(pi)], moved[len(pi) :]
        t_support = 0.5 / frequency(at_touchdown, p)  # the support that starts then
        v, w = at_touchdown[:2], at_touchdown[2]
        own = stride_points(p.neutral_xy[si], v, w, t_support)[0]  # the gait's touchdowns
        origin, axis = frame_feet(support)
        o, a = support.index(origin), support.index(axis)
        world = self.estimator.world_xy
        frame = (end_support[o], end_support[a], world[origin - 1], world[axis - 1])
        shift = self._edge_shifts(swing, predict_footholds(*frame, own), own, frame)
        touchdown = own + shift @ rot2(world_yaw(*frame))  # world shift -> body frame
        predicted = predict_footholds(*frame, touchdown)  # eqs. 6-10 of the moved touchdown
        touchdown_ground = to_body(frame_pose(ground_at_touchdown), touchdown)
        now.ground_ref = GROUND_REF.copy()
        heights = {leg: step_heights(now.ground[leg - 1], None, p.gait) for leg in swing}
        paths = {
            leg: plan(now.feet_xy[leg - 1], touchdown_ground[k], heights[leg])
            for k, leg in enumerate(swing)
        }
        body = self.step.body.retargeted(0.0, body_target(now.ground, heights, p))
        step = Step(index, paths, heights, body=body)
        feet = feet_body(now, step)
        pose = self._pose(step, feet)
        path_xy = np.vstack(
            [path_points(world[leg - 1], predicted[k]) for k, leg in enumerate(swing)]
        )
        # the next two steps' footholds (the support legs', then the swing legs' again, at the
        # same twist) to look for edges at: the farther are seen before a leg's own links hide
        # them (the hexagon's leg 1 is right in front of the camera)
        ahead = np.vstack(
            [
                planted_before(
                    stride_points(p.neutral_xy[pi], v, w, t_support)[0], v, w, t_support
                ),
                planted_before(own, v, w, 2.0 * t_support),
            ]
        )
        probes = probe_points(predict_footholds(*frame, ahead))
        footholds = Footholds(
            stamp=inputs.stamp,
            step_index=index,
            legs=np.array(swing, dtype="<i8"),
            world_xy=predicted,
            support_legs=np.array(support, dtype="<i8"),
            support_world=np.column_stack([world[pi], now.ground[pi] + self.estimator.z_offset]),
            support_body=feet[pi],
            body_pose=pose,
            path_legs=np.concatenate(
                [
                    np.repeat(np.array(swing, dtype="<i8"), PATH_POINTS),
                    np.repeat(np.array(support + swing, dtype="<i8"), len(probes) // len(ahead)),
                ]
            ),
            path_xy=np.vstack([path_xy, probes]),
            shift_xy=shift,
        )
        flat = declared_flat(footholds.world_xy, self._start_xy, p.gait.flat_start_radius_m)
        codes = {leg: footing(heights[leg], f) for leg, f in zip(swing, flat, strict=True)}
        step = replace(step, footing=codes)
        request = Request(
            footholds,
            flat,
            body.at(0.0),
            plan_z_row(inputs.tilt),
            frame_pose(ground_at_touchdown),
        )
        self.step = replace(step, request=request)
        return footholds

    def _edge_shifts(
        self,
        swing: tuple[int, ...],
        predicted: np.ndarray,
        touchdown: np.ndarray,
        frame: tuple[np.ndarray, ...],
    ) -> np.ndarray:
        """(n, 2) m, world shifts of the swing legs' `predicted` footholds off the remembered
        edges (`edges.edge_shift`), each keeping its body-frame `touchdown` (at the forecast
        touchdown, `frame` its eqs. 6-10 feet) in the leg's reach at the body height over
        flat ground; counted in `moved_footholds`."""
        p, yaw = self.params, world_yaw(*frame)
        z = -p.gait.body_height_m

        def fits(leg: int, k: int) -> Callable[[np.ndarray], bool]:
            def ok(shift: np.ndarray) -> bool:
                foot = np.append(touchdown[k] + shift @ rot2(yaw), z)[None]
                return bool(p.ceiling.headroom(leg, foot)[0] >= 0.0)

            return ok

        shifts = np.array(
            [
                edge_shift(predicted[k], self.terrain.xy, self.terrain.z, self.edges, fits(leg, k))
                for k, leg in enumerate(swing)
            ]
        )
        self.moved_footholds += int(np.any(shifts != 0.0, axis=1).sum())
        return shifts

    def _with_heights(
        self,
        step: Step,
        terrain: dict[int, float],
        path: dict[int, np.ndarray],
        started: bool,
    ) -> Step:
        """The step with the reply's terrain heights (leg id -> world z) and the terrain along
        the swing paths (leg id -> world z at its path points, nan = unknown): swings raised
        over what stands under them (`_cleared`) and planned anew, or if `started` (targets
        of it went out) the rest of them re-solved (with the raised apex only)."""
        req, now, gait = step.request, self.now, self.params.gait
        heights, paths, feet = dict(step.heights), dict(step.paths), dict(step.footing)
        fh = req.footholds
        for k, leg in enumerate(int(x) for x in fh.legs):
            z = (
                foot_height_from_terrain(
                    terrain[leg], fh.world_xy[k], fh.body_pose, req.body_z, req.plan_z
                )
                if leg in terrain
                else None
            )
            lift_z = heights[leg].lift_z
            lower = None if z is not None or req.flat[k] else self._shadow_floor(req, k, lift_z)
            heights[leg] = step_heights(lift_z, z, gait, lower)
            feet[leg] = footing(heights[leg], bool(req.flat[k]))
        target = body_target(now.ground, heights, self.params)
        body = step.body.retargeted(now.s, target) if started else step.body.replanned(target)
        for leg in heights:
            lift_off, touchdown = now.feet_xy[leg - 1], paths[leg].at(1.0)[:2]
            if leg in path and not started:
                cleared = self._cleared(leg, heights[leg], path[leg], req, body, touchdown)
                self.raised_swings += cleared != heights[leg]
                heights[leg] = cleared
            h = heights[leg]
            paths[leg] = (
                paths[leg].resolved(now.s, h.end_z, h.apex_z)
                if started
                else plan(lift_off, touchdown, h)
            )
        return replace(
            step,
            paths=paths,
            heights=heights,
            footing=feet,
            body=body,
            request=replace(req, replied=True),
        )

    def _shadow_floor(self, req: Request, k: int, lift_z: float) -> float | None:
        """Plan-frame height (m) the request's blind foothold k lands on under
        `gait.blind_footholds: step` when it lies beyond a drop from its support height
        `lift_z` (m, plan frame): the drop's lower side (`edges.shadow_floor`) within a stride
        (2 S_s: the same leg's next foothold grid was probed past the shadow). None under
        `hold` or where no drop is seen (the last support height, the paper's fallback)."""
        gait, fh = self.params.gait, req.footholds
        if gait.blind_footholds != "step":
            return None
        at = fh.world_xy[k]
        plan_0 = foot_height_from_terrain(0.0, at, fh.body_pose, req.body_z, req.plan_z)
        mem = self.terrain
        lower = shadow_floor(at, lift_z - plan_0, mem.xy, mem.z, 2.0 * gait.step_size_m)
        return None if np.isnan(lower) else plan_0 + lower

    def _blind(self, step: Step) -> bool:
        """A swing foothold of `step` is blind and blind steps are held (gait.blind_footholds)."""
        return self.params.gait.blind_footholds == "hold" and BLIND in step.footing.values()

    def _must_hold(self, step: Step) -> bool:
        """`_blind`, and the swing feet are still (nearly) where they lifted off (HOLD_BY_S):
        the step is not to be taken."""
        return self._blind(step) and self.now.s <= HOLD_BY_S

    def _held(self, step: Step, stamp: float) -> Step:
        """Not taking `step` (its swing feet back down on their lift-off points, the body
        stopped) from bus time `stamp` (s): HOLDING, counted; the step that stands instead."""
        now = self.now
        frame = frame_pose(now.ground_ref)
        for leg in step.paths:
            i = leg - 1
            now.feet_xy[i] = to_world(frame, now.feet_xy[i])  # ground frame -> body frame
            now.ground[i] += now.swing_shift[i]
            now.swing_shift[i] = 0.0
        now.s, now.twist, now.frequency = 0.0, np.zeros(3), 0.0
        self.blind_holds += 1
        self.mode = Mode(PlannerState.HOLDING, halted_at=stamp)
        z = step.body.at(now.s)
        return Step(step.index - 1, body=BodyHeight(z, z))

    def _hold_unanswered(self, stamp: float) -> None:
        """Hold a step whose height reply has not come by HOLD_BY_S while a swing foothold is
        blind without it (the height service silent: never walk on unmeasured ground)."""
        req = self.step.request
        unanswered = req is not None and not req.replied and self.now.s >= HOLD_BY_S
        if unanswered and self._blind(self.step):
            self.step = self._held(self.step, stamp)

    def _footing(self, step: Step) -> np.ndarray:
        """(6,) FOOTINGS code per leg: a swing leg's landing, a support leg's stance."""
        out = self.now.footing.copy()
        for leg, code in step.footing.items():
            out[leg - 1] = code
        return out

    def _remembered(self, fh: Footholds, terrain: dict[int, float]) -> dict[int, float]:
        """The reply's foothold heights `terrain` (leg id -> world z) with those it did not
        measure filled from the terrain memory (`edges.fill_height`: a point measured
        earlier, e.g. a probe of the step before, when the leg's own links did not yet hide
        it from the camera, on the foothold's side of the remembered edges); counted in
        `remembered_heights`."""
        out = dict(terrain)
        mem = self.terrain
        for k, leg in enumerate(int(x) for x in fh.legs):
            if leg not in out:
                z = fill_height(fh.world_xy[k], mem.xy, mem.z, self.edges, MEMORY_RADIUS_M)
                if np.isfinite(z):
                    out[leg] = z
                    self.remembered_heights += 1
        return out

    def _remember(self, fh: Footholds, reply: HeightReply) -> None:
        """Keep the reply's measured footholds and path points (`TerrainMemory`) and the
        jumps among its probes (`EdgeMemory`)."""
        path = np.where(reply.path_valid, reply.path_height, np.nan)
        if len(path) == len(fh.path_xy) and len(reply.height) == len(fh.world_xy):
            feet = np.where(reply.valid, reply.height, np.nan)
            self.terrain.add(np.vstack([fh.world_xy, fh.path_xy]), np.concatenate([feet, path]))
            n = len(fh.legs) * PATH_POINTS  # the path points; the probes follow
            self.edges.add(fh.path_xy[n:], path[n:], self.estimator.world_xy)

    def _cleared(
        self,
        leg: int,
        h: StepHeights,
        world_z: np.ndarray,
        req: Request,
        body: BodyHeight,
        touchdown: np.ndarray,
    ) -> StepHeights:
        """Leg `leg`'s heights `h` raised over the terrain along its path (`world_z` at the
        request's path points, nan = unknown; `clearance.clear_swing`), a raise out of the
        leg's reach cut back to the largest share of it in reach (bisection; `short` then
        counts what it leaves uncleared)."""
        fh, p = req.footholds, self.params
        n = len(fh.legs) * PATH_POINTS  # the path points; the probes follow
        xy = fh.path_xy[:n][fh.path_legs[:n] == leg]
        world_z = self.terrain.filled(xy, world_z)
        plan_z = np.array(
            [
                foot_height_from_terrain(z, q, fh.body_pose, req.body_z, req.plan_z)
                if np.isfinite(z)
                else np.nan
                for z, q in zip(world_z, xy, strict=True)
            ]
        )
        raised = clear_swing(h, plan_z)
        lift_off = self.now.feet_xy[leg - 1]

        def fits(t: float) -> bool:
            path = plan(lift_off, touchdown, raised_by(h, raised, t))
            return in_reach(leg, path, req.ground_end, body, p)

        if raised == h or fits(1.0):
            return raised
        lo, hi = 0.0, 1.0
        for _ in range(REACH_HALVINGS):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if fits(mid) else (lo, mid)
        cut = raised_by(h, raised, lo)
        return replace(cut, short=max(1, uncleared(cut, plan_z)))

    def _end_step(self) -> None:
        """Touchdown: the swing feet become support feet where they landed; their world
        positions are recomputed from the pose estimate (drift correction)."""
        step, now = self.step, self.now
        legs = _idx(step.paths)
        pose = self._pose(step, feet_body(now, step))  # from the old support, at touchdown
        frame = frame_pose(now.ground_ref)
        for leg, path in step.paths.items():
            end = path.at(1.0)
            now.feet_xy[leg - 1] = to_world(frame, end[:2])
            now.ground[leg - 1] = end[2] + now.swing_shift[leg - 1]
        now.swing_shift[:] = 0.0
        for leg, code in step.footing.items():
            now.footing[leg - 1] = code
            self.landings[FOOTINGS[code]] += 1
        self.clearance_short += sum(h.short > 0 for h in step.heights.values())
        self.step = Step(step.index, body=step.body.settled())
        self.estimator.place(legs, feet_body(now, self.step), pose)
        now.s = 0.0
        self.mode = self.mode.after_step()

    # --- estimate -----------------------------------------------------------------------

    def _pose(self, step: Step, feet: np.ndarray) -> np.ndarray:
        """World body pose estimate (x, y, z, yaw) from the support feet of `step`, `feet`
        its `feet_body`."""
        return self.estimator.pose(feet, ~step.swing, self.now.ground)

    def _take_over_tilt(self, inputs: TickInputs, feet: np.ndarray) -> None:
        """Move a share of the tilt command in force into the foot heights (gait.
        tilt_takeover_per_s): the legs' offsets (`tilt_feet`) grow by that share, the tilt
        controller sees the body tip by as much and unwinds it. So the plan frame returns to
        level (a robot started on a side slope learns the slope) and the tilt command to
        zero instead of wandering with every landing error. Swinging feet keep their share
        apart (`swing_shift`) until they land. `feet`: the `feet_body` before it."""
        now, (roll, pitch) = self.now, inputs.tilt
        share = self.params.gait.tilt_takeover_per_s * inputs.dt
        dz = share * (feet[:, 0] * np.sin(pitch) - feet[:, 1] * np.sin(roll))
        swing = self.step.swing
        now.ground[~swing] += dz[~swing]
        now.swing_shift[swing] += dz[swing]

    def _correct(self, fix: LpsFix | None, imu: Imu | None) -> None:
        """Pull the estimate toward this tick's IMU yaw and a new valid LPS fix."""
        p = self.params
        if imu is not None:
            self.estimator.correct_yaw(self._pose(self.step, self._feet), imu.yaw, p.k_imu)
        if fix is not None and fix.valid and fix.stamp > self._last_fix:
            self._last_fix = fix.stamp
            pose = self._pose(self.step, self._feet)
            self.estimator.correct_lps(pose, fix.position, p.k_lps, p.k_lps_z)
