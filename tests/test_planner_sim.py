"""End to end, without the bus: the planner core drives an ideal kinematic body (a planted
foot never moves in the world), which feeds the LPS and IMU back. The body must walk at the
commanded speed and direction, turn, stop smoothly, land on the predicted footholds, and step
onto terrain with the height rules."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest
from conftest import ROOT

from services.legs.core import tilt_feet
from services.planner.heights import RISE_BY_S
from services.planner.planner import HOLD_RETRY_S, LATE_REPLY_S, FootPlanner, PlannerState
from services.planner.reach import ReachCeiling
from shared.config import RobotConfig, load_config
from shared.geometry import neutral_feet
from shared.messages import (
    BLIND,
    Footholds,
    FootTargets,
    HeightReply,
    Imu,
    LpsFix,
    MotionCommand,
    TiltCommand,
)

# The figures these docs state were measured on the PhantomX-like robot (config/phantomx.yaml,
# the default until issue 13): they are checked on it.
CFG = load_config(ROOT / "config" / "phantomx.yaml")
DT = CFG.control_period_s
LPS_EVERY = round(CFG.timing.control_rate_hz / CFG.timing.lps_rate_hz)
H = CFG.gait.body_height_m


def lstsq_pose(body_xy: np.ndarray, world_xy: np.ndarray) -> np.ndarray:
    """(x, y, yaw) of the similarity that maps body onto world points, by plain least squares
    (independent of the planner's own fit)."""
    a = np.zeros((2 * len(body_xy), 4))
    a[0::2] = np.column_stack(
        [body_xy[:, 0], -body_xy[:, 1], np.ones(len(body_xy)), np.zeros(len(body_xy))]
    )
    a[1::2] = np.column_stack(
        [body_xy[:, 1], body_xy[:, 0], np.zeros(len(body_xy)), np.ones(len(body_xy))]
    )
    c, s, tx, ty = np.linalg.lstsq(a, world_xy.reshape(-1), rcond=None)[0]
    return np.array([tx, ty, math.atan2(s, c)])


def compose(pose: np.ndarray, rel: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return pose + np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1], rel[2]])


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """b in a's frame: compose(a, relative(a, b)) == b."""
    c, s = math.cos(a[2]), math.sin(a[2])
    d = b[:2] - a[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], b[2] - a[2]])


class IdealBody:
    """The body follows its planted feet exactly. At a tripod switch inside a tick no foot
    stayed planted over the whole tick: the body carries on with its last motion over that
    tick (exact at a constant twist), and the landing feet are put down where they are."""

    def __init__(self, x: float, y: float, yaw: float) -> None:
        self.pose = np.array([x, y, yaw])
        self.z = H
        self.world = self.to_world(neutral_feet(CFG))  # standing at neutral to begin with
        self.down = np.ones(6, dtype=bool)
        self.last_motion = np.zeros(4)  # body-frame dx, dy, dyaw and dz of the last tick

    def to_world(self, feet: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.pose[2]), math.sin(self.pose[2])
        xy = feet[:, :2] @ np.array([[c, -s], [s, c]]).T + self.pose[:2]
        return np.column_stack([xy, feet[:, 2] + self.z])

    def step(self, feet: np.ndarray, swing: np.ndarray) -> np.ndarray:
        """Move with this tick's foot targets; returns the mask of feet that landed."""
        down = ~swing
        before = np.append(self.pose, self.z)
        planted, landed = down & self.down, down & ~self.down
        if planted.any():
            self.pose = lstsq_pose(feet[planted, :2], self.world[planted, :2])
            self.z = float(np.mean(self.world[planted, 2] - feet[planted, 2]))
        else:  # the last tick's motion once more, in the body frame (a constant twist)
            self.pose = compose(self.pose, self.last_motion[:3])
            self.z += self.last_motion[3]
        self.world[landed] = self.to_world(feet)[landed]
        self.last_motion = np.append(relative(before[:3], self.pose), self.z - before[3])
        self.down = down
        return landed


Terrain = Callable[[np.ndarray], np.ndarray]  # (n, 2) world xy -> (n,) height


def floor(xy: np.ndarray) -> np.ndarray:
    """A flat floor at world z = 0, measured everywhere."""
    return np.zeros(len(xy))


@dataclass
class Trace:
    t: list[float] = field(default_factory=list)
    pose: list[np.ndarray] = field(default_factory=list)  # model x, y, yaw, z
    out: list[FootTargets] = field(default_factory=list)
    requests: list[Footholds] = field(default_factory=list)
    landings: list[tuple[int, np.ndarray, np.ndarray]] = field(default_factory=list)
    swing_world: list[np.ndarray] = field(default_factory=list)  # world xyz of swing feet

    def poses(self) -> np.ndarray:
        return np.array(self.pose)

    def states(self) -> list[PlannerState]:
        return [PlannerState(o.state) for o in self.out]


def reply_for(req: Footholds, terrain: Terrain | None) -> HeightReply:
    """The height reply over `terrain`; None: every height unknown."""
    n = len(req.legs)
    heights = terrain(req.world_xy) if terrain else np.zeros(n)
    return HeightReply(
        stamp=req.stamp,
        step_index=req.step_index,
        legs=req.legs,
        height=heights,
        valid=np.full(n, terrain is not None),
        snapshot=np.zeros(n, dtype=np.int64),
        snapshot_age_s=np.zeros(n),
    )


def simulate(
    command: Callable[[float], MotionCommand | None],
    seconds: float,
    terrain: Terrain | None = floor,
    reply_delay_ticks: int = 0,
    start: tuple[float, float, float] = (0.3, -0.2, 0.0),
    sensors: bool = True,
    cfg: RobotConfig = CFG,
    silent_until_s: float = 0.0,
    unknown_until_s: float = 0.0,
) -> tuple[Trace, FootPlanner]:
    """Run the core for `seconds` over `terrain` (None: no height known); `sensors` False: LPS
    and IMU only to initialise (pure legged odometry after that); requests before
    `silent_until_s` (s) get no reply (the height service down), those before
    `unknown_until_s` (s) a reply that knows no height (a restarted one, no snapshot yet)."""
    core, body, trace = FootPlanner(cfg), IdealBody(*start), Trace()
    pending: list[tuple[int, HeightReply]] = []
    for k in range(round(seconds / DT)):
        t = k * DT
        fix = np.array([body.pose[0], body.pose[1], body.z])  # measured after the last tick
        lps = LpsFix(stamp=t, position=fix, valid=True) if k % LPS_EVERY == 0 else None
        if not sensors and k > 0:
            lps = None
        imu = (
            None
            if not sensors and k > 0
            else Imu(
                stamp=t, roll=0.0, pitch=0.0, yaw=body.pose[2], gyro=np.zeros(3), accel=np.zeros(3)
            )
        )
        req = core.advance(t, DT, command(t), lps, imu, None)
        if req is not None:
            trace.requests.append(req)
            if t >= silent_until_s:
                known = terrain if t >= unknown_until_s else None
                pending.append((k + reply_delay_ticks, reply_for(req, known)))
        for due, reply in [p for p in pending if p[0] <= k]:
            core.apply_heights(reply)
            pending.remove((due, reply))
        out = core.targets(t, k)
        landed = body.step(out.feet, out.swing)
        step = trace.out[-1].step_index if trace.out else 0  # the swing that just ended
        for leg in np.flatnonzero(landed) + 1:
            trace.landings.append((step, int(leg), body.world[leg - 1].copy()))
        trace.swing_world.append(body.to_world(out.feet)[out.swing])
        trace.t.append(t)
        trace.pose.append(np.append(body.pose, body.z))
        trace.out.append(out)
    return trace, core


def landing_errors(trace: Trace) -> list[float]:
    """Distance (m) of each landing from the foothold predicted for that step and leg."""
    predicted = {
        (r.step_index, int(leg)): xy
        for r in trace.requests
        for leg, xy in zip(r.legs, r.world_xy, strict=True)
    }
    return [
        float(np.linalg.norm(world[:2] - predicted[(step, leg)]))
        for step, leg, world in trace.landings
    ]


def constant(
    speed: float,
    crab_deg: float,
    yaw_dps: float = 0.0,
    until: float = math.inf,
    settle_at: float = math.inf,
):
    """The command at t: walk until `until`, then zero; from `settle_at` on, zero with
    `settle` set (guidance: the mission is done)."""

    def command(t: float) -> MotionCommand:
        on = t < until
        return MotionCommand(
            stamp=t,
            speed=speed if on else 0.0,
            crab=math.radians(crab_deg),
            yaw_rate=math.radians(yaw_dps) if on else 0.0,
            settle=t >= settle_at,
        )

    return command


def window(trace: Trace, t0: float, t1: float) -> np.ndarray:
    t = np.array(trace.t)
    return trace.poses()[(t >= t0) & (t <= t1)]


@pytest.mark.parametrize(
    ("speed", "crab_deg"), [(0.1, 0.0), (0.12, 30.0), (0.1, 90.0), (0.08, -60.0)]
)  # within the gait's caps (gait.max_speed_mps, derived from the servo speed)
def test_body_walks_at_the_commanded_speed_and_direction(speed: float, crab_deg: float) -> None:
    trace, _ = simulate(constant(speed, crab_deg), 6.0)
    p = window(trace, 2.0, 6.0)
    velocity = (p[-1, :2] - p[0, :2]) / ((len(p) - 1) * DT)
    want = speed * np.array([math.cos(math.radians(crab_deg)), math.sin(math.radians(crab_deg))])
    assert velocity == pytest.approx(want, abs=speed * 0.005)
    assert np.abs(p[:, 2]).max() < 1e-6  # no yaw drift
    assert p[:, 3] == pytest.approx(np.full(len(p), H), abs=1e-9)  # the body keeps its height
    # the published pose estimate follows the body (LPS measured one tick late)
    est = np.array([o.body_pose for o in trace.out])
    truth = trace.poses()
    assert np.linalg.norm(est[:, :2] - truth[:, :2], axis=1).max() < 2 * speed * DT
    assert np.abs(est[:, 2] - truth[:, 3]).max() < 1e-6


def test_turning_in_place() -> None:
    yaw_dps = 20.0
    trace, _ = simulate(constant(0.0, 0.0, yaw_dps), 5.0)
    p = window(trace, 2.0, 5.0)
    rate = np.degrees(np.unwrap(p[:, 2])[-1] - p[0, 2]) / ((len(p) - 1) * DT)
    assert rate == pytest.approx(yaw_dps, rel=0.005)
    assert np.linalg.norm(trace.poses()[:, :2] - trace.poses()[0, :2], axis=1).max() < 1e-6


def test_walking_an_arc_keeps_speed_and_turn_rate_in_the_body_frame() -> None:
    # the outer foot walks speed + yaw rate * 0.26 m: within 2 S_s f_max (the caps' 0.12 m/s)
    speed, crab_deg, yaw_dps = 0.06, 20.0, 10.0
    trace, _ = simulate(constant(speed, crab_deg, yaw_dps), 6.0)
    p = window(trace, 2.0, 6.0)
    d = np.diff(p[:, :2], axis=0) / DT
    yaw = p[:-1, 2] + 0.5 * np.diff(np.unwrap(p[:, 2]))
    body_v = np.column_stack(
        [
            np.cos(yaw) * d[:, 0] + np.sin(yaw) * d[:, 1],
            -np.sin(yaw) * d[:, 0] + np.cos(yaw) * d[:, 1],
        ]
    )
    crab = math.radians(crab_deg)
    assert body_v.mean(axis=0) == pytest.approx(
        speed * np.array([math.cos(crab), math.sin(crab)]), abs=5e-4
    )
    rate = np.degrees(np.unwrap(p[:, 2])[-1] - p[0, 2]) / ((len(p) - 1) * DT)
    assert rate == pytest.approx(yaw_dps, rel=0.005)


def speeds(trace: Trace) -> np.ndarray:
    """Body planar speed per tick (0 for the first)."""
    v = np.diff(trace.poses()[:, :2], axis=0) / DT
    return np.linalg.norm(np.vstack([np.zeros(2), v]), axis=1)


def test_halts_quickly_holds_the_feet_then_stands_at_neutral() -> None:
    stop_at, gait = 4.0, CFG.gait
    seconds = stop_at + gait.halt_hold_s + 4.0
    trace, _ = simulate(constant(0.1, 30.0, until=stop_at), seconds)
    t, states, speed = np.array(trace.t), trace.states(), speeds(trace)
    v = np.diff(trace.poses()[:, :2], axis=0) / DT
    dv = np.linalg.norm(np.diff(v, axis=0), axis=1)
    walking = t[2:] < stop_at  # dv[i] ends with the pose after tick i + 2
    assert dv[walking].max() <= gait.accel_mps2 * DT * 1.05  # smooth start: the ramp
    assert dv.max() <= gait.halt_decel_mps2 * DT * 1.05  # quick, but still a ramp
    first_halt = states.index(PlannerState.HALTING)
    assert t[first_halt] == pytest.approx(stop_at)
    # at rest within the ramp time (0.1 s from 0.1 m/s), then frozen: nothing moves
    halted = [i for i, s in enumerate(states) if s is PlannerState.HALTED]
    assert t[halted[0]] - stop_at <= 0.1 / gait.halt_decel_mps2 + DT + 1e-9
    assert np.all(speed[halted[0] :] < 1e-12)
    frozen = np.array([trace.out[i].feet for i in halted])
    assert np.ptp(frozen, axis=0) == pytest.approx(np.zeros((6, 3)), abs=1e-12)
    assert trace.out[halted[0]].swing.sum() == 3  # the support tripod carries the body
    assert trace.out[halted[0]].step_frequency_hz == 0.0
    assert len(halted) * DT == pytest.approx(gait.halt_hold_s, abs=DT + 1e-9)
    # after the hold: the swing in progress ends, then one step per tripod, then standing
    stop = halted[-1] + 1
    assert states[stop] is PlannerState.STOPPING
    stand = states.index(PlannerState.STANDING, stop)
    assert all(s is PlannerState.STANDING for s in states[stand:])
    steps = [o.step_index for o in trace.out]
    assert steps[stand] - steps[halted[-1]] == 2
    final = trace.out[-1]
    assert not final.swing.any()
    assert final.feet == pytest.approx(neutral_feet(CFG), abs=1e-9)
    assert final.step_frequency_hz == 0.0
    still = window(trace, trace.t[halted[0]], seconds)
    assert np.ptp(still, axis=0) == pytest.approx(np.zeros(4), abs=1e-12)
    # foot targets never jump
    feet = np.array([o.feet for o in trace.out])
    assert np.linalg.norm(np.diff(feet, axis=0), axis=2).max() < 0.01


@pytest.mark.parametrize("halted_s", [0.0, 1.0])
def test_the_missions_end_settles_on_six_feet_at_once(halted_s: float) -> None:
    """A zero command with `settle` (guidance: the mission is done), while walking or from a
    halt: no tripod stance of gait.halt_hold_s; the swing in progress ends, then one step per
    tripod to neutral, all six feet down within three steps at the slowest step rate."""
    stop_at, gait = 4.0, CFG.gait
    settle_at = stop_at + halted_s
    walk = constant(0.1, 30.0, until=stop_at, settle_at=settle_at)
    trace, _ = simulate(walk, settle_at + 4.0)
    t, states, steps = np.array(trace.t), trace.states(), [o.step_index for o in trace.out]
    settle = int(np.searchsorted(t, settle_at - 1e-9))
    assert (PlannerState.HALTED in states[:settle]) == (halted_s > 0)
    assert states[settle] is PlannerState.STOPPING
    stand = states.index(PlannerState.STANDING, settle)
    assert set(states[settle:stand]) == {PlannerState.STOPPING}
    assert all(s is PlannerState.STANDING for s in states[stand:])
    assert steps[stand] - steps[settle] == 2
    ticks = 3 * 0.5 / gait.min_step_frequency_hz / DT  # three steps, f >= f_min
    assert stand - settle <= ticks < gait.halt_hold_s / DT
    final = trace.out[-1]
    assert not final.swing.any() and final.step_frequency_hz == 0.0
    assert final.feet == pytest.approx(neutral_feet(CFG), abs=1e-9)
    v = np.diff(trace.poses()[:, :2], axis=0) / DT
    assert np.linalg.norm(np.diff(v, axis=0), axis=1).max() <= gait.halt_decel_mps2 * DT * 1.05
    still = window(trace, t[stand], t[-1])
    assert np.ptp(still, axis=0) == pytest.approx(np.zeros(4), abs=1e-12)
    feet = np.array([o.feet for o in trace.out])
    assert np.linalg.norm(np.diff(feet, axis=0), axis=2).max() < 0.01  # no target jumps


def test_halt_resumes_the_step_where_it_stopped() -> None:
    """A zero command shorter than gait.halt_hold_s: the gait goes on from the frozen swing
    (no extra steps), the feet land on their predicted footholds, the speed comes back."""
    walk = constant(0.1, -20.0)
    trace, _ = simulate(lambda t: walk(t) if not 3.0 <= t < 4.5 else None, 8.0, sensors=False)
    states, steps = trace.states(), [o.step_index for o in trace.out]
    halted = [i for i, s in enumerate(states) if s is PlannerState.HALTED]
    assert halted and states[halted[-1] + 1] is PlannerState.WALKING
    assert PlannerState.STOPPING not in states and PlannerState.STANDING not in states[1:]
    assert steps[halted[-1] + 1] == steps[halted[0]]  # the same step goes on
    errors = landing_errors(trace)
    assert len(errors) > 10 and max(errors) < 1e-6
    assert speeds(trace)[-1] == pytest.approx(0.1, abs=1e-3)


def test_stale_command_is_a_halt() -> None:
    walk = constant(0.1, 0.0)
    trace, _ = simulate(lambda t: walk(t) if t < 3.0 else None, 4.0)
    assert trace.states()[-1] is PlannerState.HALTED
    v = np.diff(trace.poses()[:, :2], axis=0) / DT
    assert np.linalg.norm(np.diff(v, axis=0), axis=1).max() <= CFG.gait.halt_decel_mps2 * DT * 1.05
    assert speeds(trace)[-1] == 0.0


@pytest.mark.parametrize(
    ("speed", "crab_deg", "yaw_dps"), [(0.1, 0.0, 0.0), (0.15, 60.0, 0.0), (0.1, 0.0, 15.0)]
)
def test_feet_land_on_the_predicted_footholds(
    speed: float, crab_deg: float, yaw_dps: float
) -> None:
    """Fig. 9-10: predicted footholds (eqs. 6-10) vs where the feet land: exact at a constant
    command, the steps of the start-up ramp included (the planner forecasts the ramp). On
    odometry alone, so that the estimate's frame is the truth's (the LPS comes a tick late:
    the estimate then trails by about v dt, see the walking test)."""
    trace, _ = simulate(constant(speed, crab_deg, yaw_dps), 6.0, sensors=False)
    errors = landing_errors(trace)
    assert len(errors) > 10
    assert max(errors) < 1e-6


def platform(x0: float, top: float) -> Terrain:
    """A step of height `top` across the path, from world x = x0 on."""
    return lambda xy: np.where(xy[:, 0] >= x0, top, 0.0)


@pytest.mark.parametrize(
    ("delay", "sensors", "tol"),
    [(0, False, 5e-5), (3, False, 5e-5), (0, True, 1e-3)],
    ids=["lockstep", "late reply", "lockstep with LPS"],
)
def test_steps_onto_a_platform(delay: int, sensors: bool, tol: float) -> None:
    """Fig. 11-12. On odometry alone the feet land on the terrain up to the ideal model's
    extrapolation over a switch tick; with the LPS loop the z estimate trails the rising
    body by a tick (the fix measures the last tick's pose), a fraction of a mm here."""
    top = 0.04
    terrain = platform(0.8, top)
    trace, core = simulate(
        constant(0.1, 0.0, until=7.0), 11.0, terrain, reply_delay_ticks=delay, sensors=sensors
    )
    assert core.landings["flat"] == core.landings["blind"] == core.blind_holds == 0
    if not sensors:  # the planner's own belief, exact: each support height is the terrain
        under = terrain(core.estimator.world_xy)  # at that foot's world position
        assert core.now.ground == pytest.approx(under, abs=1e-12)
    for _, _, world in trace.landings:  # every foot lands on the terrain, none in the air
        assert world[2] == pytest.approx(terrain(world[None, :2])[0], abs=tol)
    assert any(abs(world[2] - top) < tol for _, _, world in trace.landings)
    z = trace.poses()[:, 3]
    # The body rises smoothly, never a jump: at most the min-jerk peak slope (1.875) of the
    # largest rise in one step (the first foot on the platform lifts the target to
    # top + apex_room over the floor), done by RISE_BY_S, at 2 f dt of step per tick.
    rise = top + core.params.apex_room - H
    ds = 2.0 * 0.1 / CFG.gait.step_size_m * DT  # 0.1 m/s: f = v / stride
    assert np.abs(np.diff(z)).max() <= 1.875 * rise * ds / RISE_BY_S
    final = trace.out[-1]
    feet_world = IdealBody(*trace.pose[-1][:3]).to_world(final.feet)[:, :2]
    under = terrain(feet_world)
    assert 0 < under.mean() < top  # standing partly on the platform
    clearance = max(
        under.mean() + H, under.max() + core.params.apex_room
    )  # heights.body_height_target
    assert z[-1] == pytest.approx(clearance, abs=tol)  # the clearance is kept
    if delay == 0:  # lockstep: the height is known at lift-off, the foot rises first
        for swing in trace.swing_world:
            assert np.all(swing[:, 2] >= terrain(swing[:, :2]) - tol)  # never into the step


def with_flat_start(radius_m: float) -> RobotConfig:
    return dataclasses.replace(
        CFG, gait=dataclasses.replace(CFG.gait, flat_start_radius_m=radius_m)
    )


HOLD = dataclasses.replace(CFG, gait=dataclasses.replace(CFG.gait, blind_footholds="hold"))


def test_declared_flat_ground_keeps_the_last_support_height_and_is_counted() -> None:
    seconds = 3.0 + CFG.gait.halt_hold_s + 4.0  # the halt, then stand: every swing landed
    cfg = with_flat_start(5.0)  # all the walk: 0.3 m
    trace, core = simulate(constant(0.1, 0.0, until=3.0), seconds, terrain=None, cfg=cfg)
    assert trace.states()[-1] is PlannerState.STANDING
    swings = 3 * trace.out[-1].step_index
    assert core.landings == {"measured": 0, "flat": swings, "blind": 0}
    assert core.blind_holds == 0
    for _, _, world in trace.landings:
        assert world[2] == pytest.approx(0.0, abs=1e-9)  # the floor they stood on


@pytest.mark.parametrize("delay", [0, 2])  # lockstep, a late reply
def test_a_blind_foothold_is_never_stepped_on_the_step_is_held(delay: int) -> None:
    """Beyond the declared-flat start the height service knows nothing: the robot steps while
    its footholds are within the radius, then holds (all six feet down, the body stopped) and
    says so; it never lands outside the radius."""
    radius, start = CFG.gait.flat_start_radius_m, np.array([0.3, -0.2])
    trace, core = simulate(
        constant(0.1, 0.0), 6.0, terrain=None, reply_delay_ticks=delay, start=(*start, 0), cfg=HOLD
    )
    assert core.landings["blind"] == 0 and core.landings["flat"] > 0
    states = trace.states()
    first = trace.t[states.index(PlannerState.HOLDING)]
    assert 2 <= core.blind_holds <= 1 + (6.0 - first) / HOLD_RETRY_S  # tried again each second
    held = trace.out[max(i for i, st in enumerate(states) if st is PlannerState.HOLDING)]
    assert not held.swing.any() and held.step_frequency_hz == 0.0
    for _, _, world in trace.landings:
        assert np.hypot(*(world[:2] - start)) <= radius + 0.02  # (the model's landing error)
    p = trace.poses()
    assert np.ptp(p[states.index(PlannerState.HOLDING) :, :2], axis=0).max() < 0.005  # stands
    assert np.all(held.footing != BLIND)


@pytest.mark.parametrize("outage", ["silent", "unknown"])
def test_a_held_step_is_tried_again_each_second_and_walks_on_once_measured(outage: str) -> None:
    """The height service down (no reply) or just restarted (a reply that knows nothing) off
    the declared-flat ground: the step is held, tried again every HOLD_RETRY_S under the same
    command, and once the footholds are measured the robot walks on, never landing blind."""
    outage_s, start = 4.0, np.array([0.3, -0.2])
    cfg = dataclasses.replace(HOLD, gait=dataclasses.replace(HOLD.gait, flat_start_radius_m=0.0))
    trace, core = simulate(constant(0.1, 0.0), 9.0, start=(*start, 0), cfg=cfg,
                           **{f"{outage}_until_s": outage_s})  # fmt: skip
    states, t = trace.states(), np.array(trace.t)
    assert states[round(0.5 / DT)] is PlannerState.HOLDING  # from the first lift-off
    assert outage_s / HOLD_RETRY_S - 1 <= core.blind_holds <= outage_s / HOLD_RETRY_S + 1
    assert core.landings["blind"] == core.landings["flat"] == 0
    p = trace.poses()
    assert np.hypot(*(p[np.searchsorted(t, outage_s)][:2] - start)) < 0.01  # held in place
    assert p[-1, 0] - start[0] > 0.2 and states[-1] is PlannerState.WALKING  # then walked on


def test_stepping_blind_when_the_operator_says_so_is_counted() -> None:
    cfg = dataclasses.replace(CFG, gait=dataclasses.replace(CFG.gait, blind_footholds="step"))
    trace, core = simulate(constant(0.1, 0.0), 6.0, terrain=None, cfg=cfg)
    assert core.blind_holds == 0 and core.landings["blind"] > 0
    assert PlannerState.HOLDING not in trace.states()
    assert trace.poses()[-1, 0] > 0.8  # walked on (from x = 0.3)
    swinging_blind = [o.footing[o.swing] for o in trace.out if o.swing.any()]
    assert any(np.any(f == BLIND) for f in swinging_blind)  # and said so


def test_a_held_step_is_tried_again_when_the_command_changes() -> None:
    turn = constant(0.0, 0.0, yaw_dps=20.0)  # on the spot: the feet stay on the start ground
    trace, core = simulate(lambda t: constant(0.1, 0.0)(t) if t < 4.0 else turn(t), 9.0,
                           terrain=None, cfg=HOLD)  # fmt: skip
    states = trace.states()
    first = states.index(PlannerState.HOLDING)
    assert trace.t[first] < 4.0 and PlannerState.WALKING in states[first:]
    assert core.blind_holds == 1 and core.landings["blind"] == 0
    assert trace.poses()[-1, 2] > 0.5  # it turned, rad


def test_too_high_a_step_is_rejected_and_held() -> None:
    terrain = platform(0.5, CFG.gait.max_step_up_m + 0.02)
    trace, core = simulate(constant(0.1, 0.0, until=4.0), 8.0, terrain, cfg=HOLD)
    assert core.blind_holds == 1 and core.landings["blind"] == 0
    assert all(world[2] == pytest.approx(0.0, abs=1e-9) for _, _, world in trace.landings)


def test_a_height_reply_is_taken_once_per_swing_and_not_too_late() -> None:
    """Before any target of the swing went out the reply replans it; a repeat, a reply for
    another step and one that comes when more than LATE_REPLY_S of the published swing is
    gone are not taken (the last counted in late_replies)."""
    core = FootPlanner(CFG)
    walk = MotionCommand(stamp=0.0, speed=0.1, crab=0.0, yaw_rate=0.0)
    imu = Imu(stamp=0.0, roll=0.0, pitch=0.0, yaw=0.0, gyro=np.zeros(3), accel=np.zeros(3))
    fix = LpsFix(stamp=0.0, position=np.array([0.0, 0.0, H]), valid=True)
    step_up = platform(-10.0, 0.01)  # every foothold 10 mm up
    first = core.advance(0.0, DT, walk, fix, imu, None)
    reply = reply_for(first, step_up)
    assert not core.apply_heights(dataclasses.replace(reply, step_index=2))  # another step
    assert core.apply_heights(reply)
    assert not core.apply_heights(reply)  # a repeat
    assert core.step.heights[1].apex_z == pytest.approx(0.01 + CFG.gait.step_height_m)
    k, second = 0, None
    while second is None:  # publish every tick, up to the next swing
        core.targets(k * DT, k)
        k += 1
        second = core.advance(k * DT, DT, walk, None, imu, None)
    while core.now.s <= LATE_REPLY_S:
        core.targets(k * DT, k)
        k += 1
        core.advance(k * DT, DT, walk, None, imu, None)
    core.targets(k * DT, k)
    before = core.step
    assert not core.apply_heights(reply_for(second, step_up))
    assert core.late_replies == 1 and core.step.paths == before.paths
    assert not core.apply_heights(reply_for(second, step_up))  # a repeat: not counted again
    assert core.late_replies == 1


def test_waits_for_a_pose_before_walking() -> None:
    core = FootPlanner(CFG)
    walk = MotionCommand(stamp=0.0, speed=0.1, crab=0.0, yaw_rate=0.0)
    imu = Imu(stamp=0.0, roll=0.0, pitch=0.0, yaw=0.5, gyro=np.zeros(3), accel=np.zeros(3))
    bad = LpsFix(stamp=0.0, position=np.zeros(3), valid=False)
    for lps in (None, bad):
        assert core.advance(0.0, DT, walk, lps, imu, None) is None
        out = core.targets(0.0, 0)
        assert out.state == PlannerState.INITIALISING.value
        assert not out.swing.any() and np.all(out.body_pose == 0)
        assert out.feet == pytest.approx(neutral_feet(CFG))
    fix = LpsFix(stamp=0.02, position=np.array([1.0, 2.0, 0.12]), valid=True)
    assert core.advance(0.02, DT, walk, fix, None, None) is None  # no IMU yaw yet
    req = core.advance(0.04, DT, walk, fix, imu, None)
    assert req is not None and list(req.legs) == [1, 3, 5]  # walking: tripod A swings first
    assert req.body_pose == pytest.approx([1.0, 2.0, 0.12, 0.5], abs=1e-9)
    assert core.targets(0.04, 2).state == PlannerState.WALKING.value


def ramp(x0: float, angle_deg: float, top: float) -> Terrain:
    """A slope up from world x = x0 to a plateau `top` high."""
    slope = math.tan(math.radians(angle_deg))
    return lambda xy: np.clip((xy[:, 0] - x0) * slope, 0.0, top)


def worst_reach_up_a_ramp() -> float:
    """The least headroom under the leg's ceiling of any swing point up a 10 deg ramp (m)."""
    ceiling = ReachCeiling.of(CFG)
    trace, _ = simulate(constant(0.1, 0.0, until=12.0), 13.0, ramp(0.5, 10.0, 0.1))
    assert trace.pose[-1][0] > 1.4  # it walked all the way up
    return min(
        ceiling.headroom(int(leg) + 1, out.feet[leg : leg + 1])[0]
        for out in trace.out
        for leg in np.flatnonzero(out.swing)
    )


def test_the_body_rises_over_the_highest_foot_to_keep_swings_in_reach(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Up a 10 deg ramp the front feet stand ~40 mm above the mean. Keeping the body
    apex_room over the highest foot, risen by mid-step, takes the swings over 20 mm closer
    to the leg's reach than the mean rule alone (measured: 19 against 42 mm past the
    ceiling, at the back of a front leg's stride; the legs clamp the rest)."""
    with_room = worst_reach_up_a_ramp()
    monkeypatch.setattr(ReachCeiling, "apex_room", lambda self, feet, step: -1.0)  # mean rule
    mean_only = worst_reach_up_a_ramp()
    assert mean_only < -0.04
    assert with_room > mean_only + 0.02


def test_planner_takes_the_tilt_command_over_into_the_foot_heights() -> None:
    """Standing with a constant tilt command, the support heights move by the legs' offsets
    of that command at gait.tilt_takeover_per_s (the tilt controller then unwinds it)."""
    core = FootPlanner(CFG)
    imu = Imu(stamp=0.0, roll=0.0, pitch=0.0, yaw=0.0, gyro=np.zeros(3), accel=np.zeros(3))
    fix = LpsFix(stamp=0.0, position=np.array([0.0, 0.0, H]), valid=True)
    core.advance(0.0, DT, None, fix, imu, TiltCommand(stamp=0.0, roll=0.0, pitch=0.0, state=""))
    start = core.targets(0.0, 0).feet
    tilt, seconds = (-0.1, 0.05), 2.0
    for k in range(1, round(seconds / DT) + 1):
        command = TiltCommand(stamp=k * DT, roll=tilt[0], pitch=tilt[1], state="")
        core.advance(k * DT, DT, None, None, imu, command)
    out = core.targets(seconds, k)
    assert out.state == PlannerState.STANDING.value
    expected = CFG.gait.tilt_takeover_per_s * seconds * tilt_feet(start, *tilt)[:, 2]
    expected -= CFG.gait.tilt_takeover_per_s * seconds * start[:, 2]
    np.testing.assert_allclose(out.feet[:, 2] - start[:, 2], expected, rtol=0.02)
    np.testing.assert_array_equal(out.feet[:, :2], start[:, :2])
