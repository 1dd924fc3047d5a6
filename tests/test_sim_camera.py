"""The depth camera's render worker: it renders beside the sim and ends with it, and a Ctrl-C
(SIGINT to the terminal's process group) is the sim's business, not the worker's."""

from __future__ import annotations

import os
import signal
import time

import numpy as np

from services.sim.camera import LATENCY_TICKS, Capture, DepthCamera
from services.sim.terrain import build_terrain
from shared.config import RobotConfig

CFG = RobotConfig()


def capture(tick: int) -> Capture:
    return Capture(tick, np.array([0.0, 0.0, 0.12]), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(18))


def test_the_worker_ignores_sigint_and_ends_with_the_camera() -> None:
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
