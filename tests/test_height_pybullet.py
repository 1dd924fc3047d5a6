"""The whole chain against pybullet's own rendering: a TinyRenderer depth image (DIRECT mode)
of a floor and a 50 mm box, the camera placed per the config mount with pybullet's own
view/projection helpers, converted to Z16 like the camera; the heights read back within mm."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest
from conftest import ROOT

from services.height.frames import CameraMount
from services.height.ring import SnapshotRing
from services.height.search import Sweep, terrain_heights
from services.height.synthetic import Intrinsics, box_on_floor, render_depth
from shared.config import load_config
from shared.geometry import rot_z

# POSE and the test points are laid out for this robot's camera mount and body height
CFG = load_config(ROOT / "config" / "phantomx.yaml")
CAM = CFG.camera
MOUNT = CameraMount.from_config(CAM)
W, H = CAM.width_px, CAM.height_px
FOV_DEG = 2 * math.degrees(math.atan((H / 2) / CAM.fy_px))
# computeProjectionMatrixFOV centres the optical axis on the image, but TinyRenderer samples
# each pixel at its lower-left corner (OpenGL rows count from the bottom), not its centre: in
# the pixel-centre convention of the camera model that is (cx, cy) = (W/2, H/2 - 1), half a
# pixel off (W - 1)/2, (H - 1)/2 on each axis (~1 mm of depth on the floor; measured here).
INTR = Intrinsics(W, H, CAM.fy_px, CAM.fy_px, W / 2, H / 2 - 1)
NEAR, FAR = 0.05, 5.0
POSE = np.array([0.3, -0.2, 0.10, 0.25])  # body x, y, z, yaw in the world
BOX = box_on_floor(0.75, -0.1, 0.20, 0.24, 0.05)


@pytest.fixture(scope="module")
def client() -> Iterator[int]:
    c = p.connect(p.DIRECT)
    floor = p.createVisualShape(p.GEOM_BOX, halfExtents=[5, 5, 0.01], physicsClientId=c)
    p.createMultiBody(0, -1, floor, basePosition=[0, 0, -0.01], physicsClientId=c)
    half = np.asarray(BOX.size) / 2
    box = p.createVisualShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
    p.createMultiBody(0, -1, box, basePosition=list(BOX.center), physicsClientId=c)
    yield c
    p.disconnect(c)


def pybullet_depth(c: int) -> np.ndarray:
    """Z16 depth of the mounted camera at POSE, from pybullet's depth buffer."""
    to_world = rot_z(POSE[3])
    eye = to_world @ MOUNT.origin + POSE[:3]
    axes = to_world @ MOUNT.rotation  # columns: camera x right, y down, z optical axis
    view = p.computeViewMatrix(eye.tolist(), (eye + axes[:, 2]).tolist(), (-axes[:, 1]).tolist())
    proj = p.computeProjectionMatrixFOV(FOV_DEG, W / H, NEAR, FAR)
    _, _, _, buf, _ = p.getCameraImage(
        W, H, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=c
    )
    d = np.asarray(buf, dtype=float).reshape(H, W)
    z = FAR * NEAR / (FAR - (FAR - NEAR) * d)  # REFERENCE.md: perpendicular depth
    valid = (z >= CAM.min_range_m) & (z <= CAM.max_range_m)
    return np.where(valid, np.rint(z * 1000), 0).astype(np.uint16)


def test_pybullet_depth_agrees_with_the_camera_model(client: int) -> None:
    """Same pixels, same depths: pybullet's camera and the analytic model agree on the axes,
    the row order and the pixel sampling (to the millimetre of Z16 rounding)."""
    ours = render_depth(POSE, MOUNT, INTR, (BOX,), CAM.min_range_m, CAM.max_range_m)
    theirs = pybullet_depth(client)
    both = (ours > 0) & (theirs > 0)
    assert both.mean() > 0.5
    diff = np.abs(ours.astype(int) - theirs.astype(int))[both]
    assert np.median(diff) == 0 and np.percentile(diff, 99) <= 1  # mm


def test_heights_from_a_pybullet_render(client: int) -> None:
    ring = SnapshotRing()
    ring.push(pybullet_depth(client), 0.001, INTR.array, POSE, 1.0)
    on_top = [(0.72, -0.12), (0.78, -0.06), (0.70, -0.15)]
    floor = [(0.62, 0.12), (0.75, 0.20), (0.55, -0.25)]
    got = terrain_heights(
        np.array(on_top + floor), ring.view(), MOUNT, Sweep(-CFG.gait.body_height_m).heights()
    )
    assert got.valid.all()
    np.testing.assert_allclose(got.height[:3], 0.05, atol=0.002)
    np.testing.assert_allclose(got.height[3:], 0.0, atol=0.002)
