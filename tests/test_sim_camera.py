"""The depth camera's render worker, spawned or forked ahead (`prefork`): it renders beside the
sim and ends with it, and a Ctrl-C (SIGINT to the terminal's process group) is the sim's
business, not the worker's."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from services.sim import camera
from services.sim.camera import LATENCY_TICKS, Capture, DepthCamera
from services.sim.terrain import build_terrain
from shared.config import RobotConfig

CFG = RobotConfig()


def capture(tick: int) -> Capture:
    return Capture(tick, np.array([0.0, 0.0, 0.12]), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(18))


def frame(forked: bool) -> np.ndarray:
    """The first frame of a camera whose worker was forked ahead or spawned."""
    if forked:
        camera.prefork()
    cam = DepthCamera(CFG, build_terrain([]), seed=1)
    try:
        assert camera._spare is None  # taken
        cam.request(capture(0))
        return cam.collect()[1]
    finally:
        cam.close()


def test_a_forked_worker_renders_what_a_spawned_one_does() -> None:
    assert np.array_equal(frame(forked=True), frame(forked=False))


def test_each_frame_comes_with_the_workers_cpu_time_so_far() -> None:
    cam = DepthCamera(CFG, build_terrain([]), seed=1)
    try:
        seen = []
        for k in range(3):
            cam.request(capture(k))
            cam.collect()
            seen.append(cam.worker_cpu_s)
        # its world and three 424x240 frames: well over a millisecond, and never less
        assert seen[0] > 1e-3 and seen == sorted(seen)
    finally:
        cam.close()


def test_a_forked_worker_nobody_takes_ends_with_the_sim_end_of_its_pipe() -> None:
    camera.prefork()
    assert camera._spare is not None
    (proc, conn), camera._spare = camera._spare, None
    conn.close()  # as when the sim exits before it builds its camera
    proc.join(5.0)
    assert proc.exitcode == 0


@pytest.mark.parametrize("forked", [False, True])
def test_the_worker_ignores_sigint_and_ends_with_the_camera(forked: bool) -> None:
    if forked:
        camera.prefork()
    cam = DepthCamera(CFG, build_terrain([]), seed=1)
    try:
        pid = cam._proc.pid
        os.kill(pid, signal.SIGINT)  # at once: the worker is still importing
        cam.request(capture(0))
        assert cam.due(LATENCY_TICKS)
        tick, image = cam.collect()
        os.kill(pid, signal.SIGINT)  # and while it waits for the next request
        time.sleep(0.2)
        assert cam._proc.is_alive() and tick == 0
        assert image.shape == (CFG.camera.height_px, CFG.camera.width_px)
    finally:
        cam.close()
    assert not cam._proc.is_alive() and cam._proc.exitcode == 0
