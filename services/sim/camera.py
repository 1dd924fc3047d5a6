"""The depth camera, rendered in a worker process beside the physics.

A frame costs ~5 ms of CPU at 424x240 (TinyRenderer, most of it a fixed per-pixel cost; the
floor is computed, not drawn: `World.render_depth`): in the sim, a quarter of a 50 Hz control
tick added to every fifth tick, on the critical path. So the sim captures the robot's pose at
tick k, a worker process holding its own copy of the world (same terrain, same generated robot)
renders it on the other core, and the sim publishes the frame, stamped with tick k's time, at
tick k + `LATENCY_TICKS`, waiting for it there if it is late (paced to the wall clock, it
publishes it once `ready` instead). The frame therefore shows the world exactly as it was at its
stamp, and in lockstep it reaches the bus at a fixed tick, so those runs stay deterministic (the
delay is also what a real camera has: ~60 ms here, RealSense ~30-70 ms).

      sim (main)                         render worker (forked ahead: `prefork`)
   tick k:   pose, joints  --request-->  reset its robot to them, render, noise, Z16
   tick k+3: publish  <-----frame------
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
import time
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from services.sim import sensors
from services.sim.terrain import Terrain
from shared.config import RobotConfig

LATENCY_TICKS = 3


@dataclass(frozen=True)
class Capture:
    """What the worker needs to render one frame: the robot at one instant."""

    tick: int
    position: np.ndarray  # (3,) m, world body origin
    orientation: np.ndarray  # (4,) quaternion x y z w
    joints: np.ndarray  # (18,) rad


def _worker(cfg: RobotConfig, terrain: Terrain, seed: int, conn: Connection) -> None:
    """Render loop of the worker process; ends when the sim closes its end of the pipe. Each
    frame goes back with the worker's CPU time so far (s), which the sim reports."""
    from services.sim.world import World  # pybullet lives in this process only

    world = World(cfg, terrain)
    rng = np.random.default_rng(seed)
    cam = cfg.camera
    while True:
        try:
            cap: Capture | None = conn.recv()
        except EOFError:
            break
        if cap is None:
            break
        world.pose_robot(cap.position, cap.orientation, cap.joints)
        z = world.render_depth(*sensors.camera_pose(cam, cap.position, world.body().rotation))
        z = sensors.stereo_noise(rng, z, cam.fx_px, cam.baseline_m, cam.noise_subpixel)
        image = sensors.depth_to_z16(z, cam.min_range_m, cam.max_range_m)
        conn.send((cap.tick, image, time.process_time()))
    world.close()


def _forked_worker(parent: Connection, conn: Connection) -> None:
    """A worker forked ahead (`prefork`): waits for its world (cfg, terrain, seed), then
    renders; ends if the sim closes the pipe first."""
    parent.close()  # the sim's end: this copy would keep the pipe open after the sim dies
    try:
        cfg, terrain, seed = conn.recv()
    except EOFError:
        return
    _worker(cfg, terrain, seed, conn)


_spare: tuple[mp.process.BaseProcess, Connection] | None = None  # `prefork`'s, until taken


def _start(
    ctx: mp.context.BaseContext, target: Any, args: tuple[Any, ...]
) -> mp.process.BaseProcess:
    """A daemon worker process, started with SIGINT ignored (which a new Python keeps from
    its first line, a forked one inherits): a Ctrl-C in the terminal reaches the whole process
    group, and the sim, not the worker, decides when rendering ends (the worker ends when the
    sim closes the pipe or dies)."""
    proc = ctx.Process(target=target, args=args, daemon=True, name="sim-depth")
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        proc.start()
    finally:
        signal.signal(signal.SIGINT, previous)
    return proc


def prefork() -> None:
    """Fork the render worker now, while this process has no thread, no Zenoh session and no
    physics client: it starts with the imports done (a spawned one spends ~0.3 CPU-s on its
    interpreter and imports); the next `DepthCamera` takes it."""
    global _spare
    ctx = mp.get_context("fork")
    conn, child = ctx.Pipe()
    proc = _start(ctx, _forked_worker, (conn, child))
    child.close()
    _spare = (proc, conn)


class DepthCamera:
    """Requests frames from the worker and hands them back at their delivery tick."""

    def __init__(self, cfg: RobotConfig, terrain: Terrain, seed: int) -> None:
        global _spare
        if _spare is not None:  # forked ahead: handed its world
            (self._proc, self._conn), _spare = _spare, None
            self._conn.send((cfg, terrain, seed))
        else:
            ctx = mp.get_context("spawn")  # never fork a process that holds a physics client
            self._conn, child = ctx.Pipe()
            self._proc = _start(ctx, _worker, (cfg, terrain, seed, child))
            child.close()
        self._pending: deque[int] = deque()
        self.worker_cpu_s = 0.0  # the worker's CPU time (s) as of its last frame collected

    def request(self, capture: Capture) -> None:
        self._conn.send(capture)
        self._pending.append(capture.tick)

    def due(self, tick: int) -> bool:
        """A frame is to be published at this tick."""
        return bool(self._pending) and self._pending[0] + LATENCY_TICKS <= tick

    def ready(self) -> bool:
        """The worker has rendered the oldest requested frame and is sending it (`collect` waits
        for no rendering)."""
        return bool(self._pending) and self._conn.poll()

    def collect(self) -> tuple[int, np.ndarray]:
        """The oldest requested frame (capture tick, Z16 image); blocks until rendered."""
        tick, image, self.worker_cpu_s = self._conn.recv()
        assert tick == self._pending.popleft(), "frames come back in request order"
        return tick, image

    def close(self) -> None:
        with contextlib.suppress(BrokenPipeError, OSError):
            self._conn.send(None)
        self._proc.join(2.0)
        if self._proc.is_alive():
            self._proc.kill()
