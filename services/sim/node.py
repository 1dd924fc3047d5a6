"""The sim node: steps the world in lockstep with the control chain and publishes the clock,
the sensors and the ground truth (docs/architecture.md, "One tick, in lockstep").

Tick k (stamp k * period): the physics has been stepped with the command of tick k - 1; the
node publishes sensors/imu, sensors/joints, sensors/lps (at timing.lps_rate_hz),
sensors/depth (at camera.rate_hz), truth/state, truth/touchdown and truth/collision events,
then clock(k) last. It then waits for cmd/joints stamped at or after tick k as long as the
legs service is alive (at most timing.lockstep_timeout_s, for a frozen one), applies it and
steps; without it (legs gone or frozen) the tick is missed: counted in `missed_ticks` (status
and the run's end RunInfo), the servos hold the last command. With --hold-for (an unpaced
`hexapod run` passes the recorder) no tick is published while that service is gone.
A command is bus input: targets outside the joint limits are clipped and counted
(`clipped_targets`; legs never send one).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import numpy as np

from services.sim import sensors
from services.sim.camera import Capture, DepthCamera
from services.sim.terrain import Terrain, build_terrain, terrain_height
from services.sim.truth import ContactTracker, classify_contacts
from services.sim.world import BodyState, World
from shared import keys
from shared import messages as m
from shared.config import RobotConfig, resolve_run_config
from shared.geometry import body_ik, body_to_world, neutral_feet
from shared.runtime import Node, parse_overrides, service_main
from shared.scenario import Scenario, load_scenario

SETTLE_S = 0.2  # physics time the robot stands in its start pose before tick 0
WAIT_FOR_TIMEOUT_S = 60.0
WAIT_FOR_LOG_S = 5.0


def start_height(cfg: RobotConfig, terrain: Terrain, x: float, y: float, yaw: float) -> float:
    """Body origin z at the start: gait.body_height_m above the highest terrain under the body
    origin and the neutral feet, so that no foot starts inside the terrain."""
    feet = body_to_world(np.array([x, y, 0.0]), np.array([0.0, 0.0, yaw]), neutral_feet(cfg))
    xs, ys = np.append(feet[:, 0], x), np.append(feet[:, 1], y)
    return float(terrain_height(terrain, xs, ys).max()) + cfg.gait.body_height_m


class Sim:
    """The simulator's tick loop on the bus."""

    def __init__(self, node: Node, cfg: RobotConfig, scenario: Scenario, args: argparse.Namespace):
        self.node, self.cfg, self.scenario = node, cfg, scenario
        self.period = cfg.control_period_s
        duration = scenario.duration_s if args.duration is None else args.duration
        self.end_tick = round(duration / self.period) if duration > 0 else None
        self.realtime = args.realtime
        self.wait_for = [s for s in (args.wait_for or "").split(",") if s]
        self.hold_for = [s for s in (args.hold_for or "").split(",") if s]
        self.held_s = 0.0  # wall time the ticks waited for a --hold-for service
        self.terrain = build_terrain(scenario.terrain)
        self.world = World(cfg, self.terrain, gui=args.gui)
        self.imu_rng, self.lps_rng = sensors.sensor_rngs(cfg.sim.seed, 2)
        self.camera = DepthCamera(cfg, self.terrain, seed=cfg.sim.seed + 1)
        self.tracker = ContactTracker()
        self.cmd = node.subscribe(
            "cmd/joints", max_age_s=cfg.timing.max_age_joints_s, actuating=True
        )
        self.out = {
            k: node.publisher(k)
            for k in (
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
        }
        self.sources: dict[str, float] = {}  # sensor key -> stamp of its latest sample
        self.heard: set[str] = set()  # services whose status reached us
        self._status_sub = node.session.declare_subscriber(
            f"{keys.PREFIX}/{node.robot}/status/*",
            lambda sample: self.heard.add(str(sample.key_expr).rsplit("/", 1)[-1]),
        )
        self.started = False
        self.tick = 0
        self.missed = 0
        self.finished = False
        # Wall time spent stepping the physics, publishing (without rendering) and rendering.
        self.physics_s = 0.0
        self.publish_s = 0.0
        self.render_s = 0.0
        self.frames = 0
        self.wall0 = 0.0
        self.v_prev = np.zeros(3)

    # --- start and end --------------------------------------------------------------------

    def place_robot(self) -> None:
        """The start pose, held by the servos while it settles."""
        s = self.scenario.start
        x, y, yaw = float(s["x_m"]), float(s["y_m"]), math.radians(s["yaw_deg"])
        z = start_height(self.cfg, self.terrain, x, y, yaw)
        stance, _ = body_ik(self.cfg, neutral_feet(self.cfg))
        self.world.reset(np.array([x, y, z]), yaw, stance)
        for _ in range(round(SETTLE_S / self.period)):
            self.world.step()
        self.v_prev = self.world.body().velocity

    def start(self) -> None:
        """Wait for the services, announce the run and publish tick 0 (called from the node's
        loop, once the sim itself is alive)."""
        self.started = True
        self._wait_for_services()
        self.node.state = "running"
        details = {
            "duration_s": self._duration(),
            "period_s": self.period,
            "realtime": self.realtime,
            "seed": self.cfg.sim.seed,
        }
        self._run_info("start", details)
        self.wall0 = time.monotonic()
        self._publish_tick()

    def _duration(self) -> float:
        return 0.0 if self.end_tick is None else self.end_tick * self.period

    def _wait_for_services(self) -> None:
        node = self.node
        node.state = "waiting"
        deadline = time.monotonic() + WAIT_FOR_TIMEOUT_S
        next_log = time.monotonic()
        # Alive and heard from: a service's first status comes ~1 s after it went alive, by
        # when its subscriptions have reached us, so tick 0 is not lost on anyone.
        while missing := [s for s in self.wait_for if s not in node.alive or s not in self.heard]:
            now = time.monotonic()
            if now >= deadline:
                node.log.warning("starting without %s after %.0f s", missing, WAIT_FOR_TIMEOUT_S)
                return
            if now >= next_log:
                node.log.info("waiting for %s", ", ".join(missing))
                next_log = now + WAIT_FOR_LOG_S
            if node.stopping:
                return
            time.sleep(0.05)
        if self.wait_for:
            node.log.info("all of %s alive", ", ".join(self.wait_for))

    def _run_info(self, event: str, details: dict) -> None:
        self.out["run"].put(
            m.RunInfo(
                stamp=self.tick * self.period,
                scenario=self.scenario.name,
                event=event,
                ticks=self.tick,
                missed_ticks=self.missed,
                details=details,
            )
        )

    def _stats(self) -> dict[str, float | int]:
        wall = time.monotonic() - self.wall0
        sim_time = self.tick * self.period
        return {
            "sim_time": sim_time,
            "ticks": self.tick,
            "missed_ticks": self.missed,
            "real_time_factor": sim_time / wall if wall > 0 else 0.0,
            "wall_time_s": wall,
            "physics_ms": 1e3 * self.physics_s / max(self.tick, 1),
            "publish_ms": 1e3 * self.publish_s / (self.tick + 1),
            "render_wait_ms": 1e3 * self.render_s / max(self.frames, 1),
            "held_s": self.held_s,
        }

    def finish(self, completed: bool) -> None:
        """Announce the end of the run (once): at the duration, or when stopped early."""
        if self.started and not self.finished:
            self.finished = True
            self.node.state = "done"
            stats = {**self._stats(), "completed": completed}
            self._run_info("end", stats)
            self.node.log.info("run %s: %s", "done" if completed else "stopped", stats)

    def close(self) -> None:
        self.finish(completed=False)
        self.camera.close()
        self.world.close()

    # --- one tick -------------------------------------------------------------------------

    def step(self) -> None:
        """Wait for the command of the current tick, step the physics, publish the next tick."""
        if not self.started:
            self.start()
            return
        stamp = self.tick * self.period
        msg = self.cmd.wait_stamp(stamp, self.cfg.timing.lockstep_timeout_s)
        if msg is None or msg.stamp < stamp - self.period / 2:
            self.missed += 1
            self.node.counters.add("missed_ticks")
            why = "frozen" if self.cmd.publisher_alive() else "gone"
            self.node.log_limited("missed", f"tick {self.tick} missed: legs {why}; holding")
        t0 = time.perf_counter()
        held = self.cmd.fresh(stamp)  # None when stale: the servos hold their last target
        if held is not None and (clipped := self.world.set_targets(held.position)):
            self.node.counters.add("clipped_targets", clipped)
        self.world.step()
        self.tick += 1
        self.physics_s += time.perf_counter() - t0
        if self.realtime:
            time.sleep(max(0.0, self.wall0 + self.tick * self.period - time.monotonic()))
        self._hold_for_services()
        self._publish_tick()
        if self.end_tick is not None and self.tick >= self.end_tick:
            self.finish(completed=True)
            self.node.stop()

    def _hold_for_services(self) -> None:
        """A lockstep run never advances unrecorded: while a --hold-for service (the recorder)
        is gone, the next tick waits for it to return (its token comes after its subscriptions),
        at most timing.lockstep_timeout_s, then goes on and says so."""
        node = self.node
        if not (gone := [s for s in self.hold_for if s not in node.alive]):
            return
        node.log.warning("tick %d waits for %s", self.tick, ", ".join(gone))
        node.counters.add("holds")
        t0 = time.monotonic()
        deadline = t0 + self.cfg.timing.lockstep_timeout_s
        while [s for s in self.hold_for if s not in node.alive] and not node.stopping:
            if time.monotonic() >= deadline:
                node.log.warning("tick %d goes on without %s", self.tick, ", ".join(gone))
                break
            time.sleep(0.01)
        self.held_s += time.monotonic() - t0

    def _publish_tick(self) -> None:
        t0, render_before = time.perf_counter(), self.render_s
        k, stamp, cfg = self.tick, self.tick * self.period, self.cfg
        faults = sensors.active_faults(self.scenario.events, stamp)
        body = self.world.body()
        accel = sensors.specific_force(
            self.v_prev, body.velocity, self.period, body.rotation, cfg.sim.gravity_mps2
        )
        self.v_prev = body.velocity
        if "imu_dropout" not in faults:
            self._publish_imu(stamp, body, accel)
        js = self.world.joint_states()
        self._put_sensor(
            "sensors/joints",
            m.JointState(stamp=stamp, position=js.position, velocity=js.velocity, effort=js.effort),
        )
        if self._due(k, cfg.timing.lps_rate_hz, "lps_dropout", faults):
            pos = sensors.lps_position(self.lps_rng, body.position, cfg.sim.lps_noise_m)
            self._put_sensor("sensors/lps", m.LpsFix(stamp=stamp, position=pos, valid=True))
        if self._due(k, cfg.camera.rate_hz, "depth_dropout", faults):
            pos, orn = self.world.base_pose()
            self.camera.request(Capture(k, pos, orn, self.world.joint_states().position))
        if self.camera.due(k):
            self._publish_depth()
        self._publish_truth(stamp, body)
        self.out["clock"].put(
            m.Clock(
                stamp=stamp, tick=k, period_s=self.period, lockstep=True, sources=dict(self.sources)
            )
        )
        self.publish_s += (time.perf_counter() - t0) - (self.render_s - render_before)
        self.node.bus_time = stamp
        self.node.details.update(self._stats())

    def _put_sensor(self, suffix: str, msg: m.Message) -> None:
        """Publish a sensor sample and remember its stamp for the clock's `sources`."""
        self.sources[suffix] = msg.stamp
        self.out[suffix].put(msg)

    def _due(self, tick: int, rate_hz: float, fault: str, faults: set[str]) -> bool:
        return sensors.sample_due(tick, self.period, rate_hz) and fault not in faults

    def _publish_imu(self, stamp: float, body: BodyState, accel: np.ndarray) -> None:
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
        self._put_sensor(
            "sensors/imu",
            m.Imu(
                stamp=stamp,
                roll=float(r.rpy[0]),
                pitch=float(r.rpy[1]),
                yaw=float(r.rpy[2]),
                gyro=r.gyro,
                accel=r.accel,
            ),
        )

    def _publish_depth(self) -> None:
        """The frame captured LATENCY_TICKS ago, stamped with its capture time."""
        cam = self.cfg.camera
        t0 = time.perf_counter()
        tick, image = self.camera.collect()
        self.render_s += time.perf_counter() - t0  # time spent waiting for the worker
        self.frames += 1
        self._put_sensor(
            "sensors/depth",
            m.DepthImage(
                stamp=tick * self.period,
                depth=image,
                fx=cam.fx_px,
                fy=cam.fy_px,
                cx=cam.cx_px,
                cy=cam.cy_px,
                depth_scale_m=0.001,
            ),
        )

    def _publish_truth(self, stamp: float, body: BodyState) -> None:
        tips, feet = self.world.feet()  # truth reports the foot sphere centres
        lc = classify_contacts(self.world.contacts())
        self.out["truth/state"].put(
            m.TruthState(
                stamp=stamp,
                tick=self.tick,
                position=body.position,
                rpy=body.rpy,
                feet=feet,
                contact=lc.foot,
                force=lc.force,
                body_ground_contact=lc.body,
            )
        )
        clearance = tips[:, 2] - terrain_height(self.terrain, tips[:, 0], tips[:, 1])
        touchdowns, collisions = self.tracker.update(lc, clearance)
        for leg in touchdowns:
            x, y = feet[leg - 1, :2]
            self.out["truth/touchdown"].put(
                m.TruthTouchdown(
                    stamp=stamp,
                    leg=leg,
                    position=feet[leg - 1],
                    terrain_height=float(terrain_height(self.terrain, x, y)),
                )
            )
        for c in collisions:
            self.out["truth/collision"].put(
                m.TruthCollision(stamp=stamp, leg=c.leg, link=c.link, position=c.position)
            )


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="flat-straight", help="scenario name or YAML path")
    p.add_argument(
        "--duration",
        type=float,
        help="stop after this many sim seconds (default: the scenario's; 0 = forever)",
    )
    p.add_argument("--realtime", action="store_true", help="also pace ticks to the wall clock")
    p.add_argument("--gui", action="store_true", help="open the pybullet window")
    p.add_argument(
        "--hold-for",
        default="",
        metavar="A,B",
        help="services without which no tick is published (lockstep runs hold for the recorder "
        "while it restarts, at most timing.lockstep_timeout_s)",
    )
    p.add_argument(
        "--wait-for",
        default="",
        metavar="A,B,C",
        help=f"services that must be alive before tick 0 (waits up to {WAIT_FOR_TIMEOUT_S:.0f} s)",
    )


def build(node: Node, args: argparse.Namespace) -> Callable[[], None]:
    scenario = load_scenario(args.scenario)
    # Started by hand without a run config, the sim still honours the scenario's overrides;
    # a launcher's run config already holds them (shared.config.resolve_run_config).
    node.cfg = resolve_run_config(args.config, scenario, parse_overrides(args.set))
    sim = Sim(node, node.cfg, scenario, args)
    node.on_shutdown(sim.close)
    sim.place_robot()
    return sim.step


def main() -> int:
    return service_main(
        "sim", "pybullet simulator: physics, sensors, ground truth.", build, add_args
    )
