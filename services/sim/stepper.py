"""The sim's tick logic without a bus: physics, sensors, ground truth and the run's bookkeeping.

`Stepper` owns the world, the depth camera, the sensor noise streams, the contact tracker,
the scenario's faults and the tick counter. `begin()` returns tick 0's messages, `advance()`
applies a command, steps the physics and returns the next tick's; each message comes with the
key suffix it goes to (`shared.keys`), in publishing order, the clock last
(docs/architecture.md, "One tick, in lockstep"). The node publishes them and does all the
waiting (services.sim.node); nothing here waits on another service or sleeps, except on the
depth worker in lockstep (below).

Depth frames: captured at tick k, rendered by the worker, published at tick k + LATENCY_TICKS
stamped with tick k's time. In lockstep the stepper waits for the worker there, so runs are
deterministic; paced to the wall clock (`realtime`) it never waits: a frame goes out at the
first tick, at or after its due tick, by which the worker has it, and one that misses its due
tick is counted in `late_frames`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from services.sim import sensors
from services.sim.camera import LATENCY_TICKS, Capture, DepthCamera
from services.sim.terrain import Terrain, build_terrain, terrain_height
from services.sim.truth import ContactTracker, classify_contacts
from services.sim.world import BodyState, World
from shared import messages as m
from shared.config import RobotConfig
from shared.geometry import body_ik, body_to_world, neutral_feet
from shared.scenario import Scenario

SETTLE_S = 0.2  # s: physics time the robot stands in its start pose before tick 0
# Every key suffix the stepper returns messages for.
PUBLISHES = (
    "clock",
    "sensors/imu",
    "sensors/joints",
    "sensors/lps",
    "sensors/depth",
    "truth/state",
    "truth/touchdown",
    "truth/collision",
    "run",
)
Outbox = list[tuple[str, m.Message]]
Count = Callable[[str, int], None]


def start_height(
    cfg: RobotConfig,
    terrain: Terrain,
    x: float,
    y: float,
    yaw: float,
    height_m: float | None = None,
) -> float:
    """Body origin z at the start: `height_m` (default gait.body_height_m) above the highest
    terrain under the body origin and the neutral feet, so that no foot starts inside it."""
    feet = body_to_world(np.array([x, y, 0.0]), np.array([0.0, 0.0, yaw]), neutral_feet(cfg))
    xs, ys = np.append(feet[:, 0], x), np.append(feet[:, 1], y)
    height = cfg.gait.body_height_m if height_m is None else height_m
    return float(terrain_height(terrain, xs, ys).max()) + height


def _no_count(_name: str, _n: int) -> None:
    pass


class Stepper:
    """One simulated run, tick by tick. `count(name, n)` receives the counts a status reports
    (`clipped_targets`, `late_frames`)."""

    def __init__(
        self,
        cfg: RobotConfig,
        scenario: Scenario,
        *,
        duration_s: float | None = None,
        realtime: bool = False,
        gui: bool = False,
        count: Count = _no_count,
    ) -> None:
        self.cfg, self.scenario, self.realtime, self._count = cfg, scenario, realtime, count
        self.period = cfg.control_period_s
        duration = scenario.duration_s if duration_s is None else duration_s
        self.end_tick = round(duration / self.period) if duration > 0 else None
        self.terrain = build_terrain(scenario.terrain)
        self.world = World(cfg, self.terrain, gui=gui)
        self.imu_rng, self.lps_rng = sensors.sensor_rngs(cfg.sim.seed, 2)
        self.camera = DepthCamera(cfg, self.terrain, seed=cfg.sim.seed + 1)
        self.tracker = ContactTracker()
        self.torque = cfg.lifecycle.power_up == "ready"  # the servos are driven
        self.sources: dict[str, float] = {}  # sensor key -> stamp of its latest sample
        self.tick = 0
        self.missed = 0
        # Wall time spent stepping the physics, reading sensors and truth, waiting for frames.
        self.physics_s = 0.0
        self.sense_s = 0.0
        self.render_s = 0.0
        self.frames = 0
        self.late_frames = 0
        self.wall0: float | None = None  # set by begin()
        self._place_robot()
        self.v_prev = self.world.body().velocity

    @property
    def stamp(self) -> float:
        """Sim time of the current tick, s."""
        return self.tick * self.period

    @property
    def done(self) -> bool:
        """The run has reached its duration."""
        return self.end_tick is not None and self.tick >= self.end_tick

    def _place_robot(self) -> None:
        """The start pose, held by the servos while it settles; powered up disarmed
        (lifecycle.power_up), the seated pose with the joints limp."""
        s, lc = self.scenario.start, self.cfg.lifecycle
        x, y, yaw = float(s["x_m"]), float(s["y_m"]), math.radians(s["yaw_deg"])
        height = self.cfg.gait.body_height_m if self.torque else lc.seat_height_m
        z = start_height(self.cfg, self.terrain, x, y, yaw, height)
        pose, _ = body_ik(self.cfg, neutral_feet(self.cfg, height))
        self.world.reset(np.array([x, y, z]), yaw, pose)
        if not self.torque:
            self.world.release()
        for _ in range(round(SETTLE_S / self.period)):
            self.world.step()

    # --- the run's start and end ----------------------------------------------------------

    def run_start(self) -> tuple[str, m.RunInfo]:
        """The run's start announcement (before `begin`)."""
        duration = 0.0 if self.end_tick is None else self.end_tick * self.period
        details = {
            "duration_s": duration,
            "period_s": self.period,
            "realtime": self.realtime,
            "seed": self.cfg.sim.seed,
        }
        return self._run_info("start", details)

    def run_end(self, completed: bool, **extra: float) -> tuple[str, m.RunInfo]:
        """The run's end announcement: `stats()`, the node's `extra` ones and `completed`."""
        return self._run_info("end", {**self.stats(), **extra, "completed": completed})

    def _run_info(self, event: str, details: dict) -> tuple[str, m.RunInfo]:
        info = m.RunInfo(
            stamp=self.stamp,
            scenario=self.scenario.name,
            event=event,
            ticks=self.tick,
            missed_ticks=self.missed,
            details=details,
        )
        return "run", info

    def stats(self) -> dict[str, float | int]:
        """Progress and the wall-clock cost per tick (physics, sensing) and per frame (waiting
        for the worker), since `begin`; the render worker's CPU time (s) as of its last frame."""
        wall = 0.0 if self.wall0 is None else time.monotonic() - self.wall0
        return {
            "sim_time": self.stamp,
            "ticks": self.tick,
            "missed_ticks": self.missed,
            "real_time_factor": self.stamp / wall if wall > 0 else 0.0,
            "wall_time_s": wall,
            "physics_ms": 1e3 * self.physics_s / max(self.tick, 1),
            "sense_ms": 1e3 * self.sense_s / (self.tick + 1),
            "render_wait_ms": 1e3 * self.render_s / max(self.frames, 1),
            "late_frames": self.late_frames,
            "render_cpu_s": round(self.camera.worker_cpu_s, 3),
        }

    def close(self) -> None:
        self.camera.close()
        self.world.close()

    # --- ticks ----------------------------------------------------------------------------

    def begin(self) -> Outbox:
        """Tick 0's messages; starts the wall clock of `stats`."""
        assert self.wall0 is None, "begin() once"
        self.wall0 = time.monotonic()
        return self._tick_messages()

    def advance(
        self, command: m.JointCommand | None, *, missed: bool = False, torque: bool | None = None
    ) -> Outbox:
        """Apply `command` (None: the servos hold their last target; targets outside the joint
        limits are clipped and counted, a command being bus input), step the physics one tick
        and return the next tick's messages. `missed`: the chain did not answer this tick
        (counted in `missed_ticks`). `torque` (control/mode; None: as before): False lets the
        joints go limp and ignores the command."""
        assert self.wall0 is not None, "begin() first"
        self.missed += int(missed)
        t0 = time.perf_counter()
        if torque is not None and torque != self.torque:
            self.torque = torque
            if not torque:
                self.world.release()
        clipped = self.torque and command is not None and self.world.set_targets(command.position)
        if clipped:
            self._count("clipped_targets", clipped)
        self.world.step()
        self.tick += 1
        self.physics_s += time.perf_counter() - t0
        return self._tick_messages()

    def _tick_messages(self) -> Outbox:
        """Sensors (in `sources`), truth, then the clock listing the sensor stamps so far."""
        t0, render_before = time.perf_counter(), self.render_s
        k, stamp, cfg = self.tick, self.stamp, self.cfg
        faults = sensors.active_faults(self.scenario.events, stamp)
        body = self.world.body()
        accel = sensors.specific_force(
            self.v_prev, body.velocity, self.period, body.rotation, cfg.sim.gravity_mps2
        )
        self.v_prev = body.velocity
        out: Outbox = []
        if "imu_dropout" not in faults:
            out.append(("sensors/imu", self._imu(stamp, body, accel)))
        js = self.world.joint_states()
        joints = m.JointState(
            stamp=stamp, position=js.position, velocity=js.velocity, effort=js.effort
        )
        out.append(("sensors/joints", joints))
        if self._due(k, cfg.timing.lps_rate_hz, "lps_dropout", faults):
            pos = sensors.lps_position(self.lps_rng, body.position, cfg.sim.lps_noise_m)
            out.append(("sensors/lps", m.LpsFix(stamp=stamp, position=pos, valid=True)))
        if self._due(k, cfg.camera.rate_hz, "depth_dropout", faults):
            pos, orn = self.world.base_pose()
            self.camera.request(Capture(k, pos, orn, self.world.joint_states().position))
        out += [("sensors/depth", frame) for frame in self._frames(k)]
        self.sources.update((suffix, msg.stamp) for suffix, msg in out)
        out += self._truth(stamp, body)
        clock = m.Clock(
            stamp=stamp, tick=k, period_s=self.period, lockstep=True, sources=dict(self.sources)
        )
        out.append(("clock", clock))
        self.sense_s += (time.perf_counter() - t0) - (self.render_s - render_before)
        return out

    def _due(self, tick: int, rate_hz: float, fault: str, faults: set[str]) -> bool:
        return sensors.sample_due(tick, self.period, rate_hz) and fault not in faults

    def _imu(self, stamp: float, body: BodyState, accel: np.ndarray) -> m.Imu:
        s = self.cfg.sim
        r = sensors.imu_reading(
            self.imu_rng,
            body.rpy,
            body.rotation,
            body.omega,
            accel,
            math.radians(s.imu_noise_deg),
            math.radians(s.gyro_noise_dps),
        )
        return m.Imu(
            stamp=stamp,
            roll=float(r.rpy[0]),
            pitch=float(r.rpy[1]),
            yaw=float(r.rpy[2]),
            gyro=r.gyro,
            accel=r.accel,
        )

    def _frames(self, tick: int) -> list[m.DepthImage]:
        """The frames due by `tick`, stamped with their capture time: waited for in lockstep,
        only those the worker has finished when paced to the wall clock."""
        out = []
        while self.camera.due(tick) and not (self.realtime and not self.camera.ready()):
            t0 = time.perf_counter()
            captured, image = self.camera.collect()
            self.render_s += time.perf_counter() - t0  # time spent waiting for the worker
            self.frames += 1
            if tick > captured + LATENCY_TICKS:
                self.late_frames += 1
                self._count("late_frames", 1)
            out.append(self._depth_image(captured, image))
        return out

    def _depth_image(self, captured: int, image: np.ndarray) -> m.DepthImage:
        cam = self.cfg.camera
        return m.DepthImage(
            stamp=captured * self.period,
            depth=image,
            fx=cam.fx_px,
            fy=cam.fy_px,
            cx=cam.cx_px,
            cy=cam.cy_px,
            depth_scale_m=0.001,
        )

    def _truth(self, stamp: float, body: BodyState) -> Outbox:
        """The body's state, then this tick's touchdown and collision events."""
        tips, feet = self.world.feet()  # truth reports the foot sphere centres
        lc = classify_contacts(self.world.contacts())
        state = m.TruthState(
            stamp=stamp,
            tick=self.tick,
            position=body.position,
            rpy=body.rpy,
            feet=feet,
            contact=lc.foot,
            force=lc.force,
            body_ground_contact=lc.body,
        )
        out: Outbox = [("truth/state", state)]
        clearance = tips[:, 2] - terrain_height(self.terrain, tips[:, 0], tips[:, 1])
        touchdowns, collisions = self.tracker.update(lc, clearance)
        for leg in touchdowns:
            x, y = feet[leg - 1, :2]
            ground = float(terrain_height(self.terrain, x, y))
            td = m.TruthTouchdown(
                stamp=stamp, leg=leg, position=feet[leg - 1], terrain_height=ground
            )
            out.append(("truth/touchdown", td))
        for c in collisions:
            hit = m.TruthCollision(stamp=stamp, leg=c.leg, link=c.link, position=c.position)
            out.append(("truth/collision", hit))
        return out
