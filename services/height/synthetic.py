"""Analytic depth images from the camera model, for tests and the benchmark: a flat floor at
world z = 0 and axis-aligned boxes on it, seen from a body pose through the configured mount.

Each pixel's ray (back-projected with z_c = 1, so its ray parameter IS the perpendicular
depth) is cut with the floor plane and with each box (slab method); the nearest hit wins.
Depth outside [min_range, max_range] reads 0, as on the RealSense.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.height.frames import CameraMount, back_project, camera_to_body
from services.height.ring import LEVEL
from shared.geometry import rot_rpy

_EPS = 1e-12


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the world: centre (x, y, z) and full size (m)."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]


def box_on_floor(x: float, y: float, size_x: float, size_y: float, height: float) -> Box:
    """A box standing on the floor, centred at (x, y)."""
    return Box((x, y, height / 2), (size_x, size_y, height))


@dataclass(frozen=True)
class Intrinsics:
    """Image size and pinhole parameters (px)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def array(self) -> np.ndarray:
        return np.array([self.fx, self.fy, self.cx, self.cy])


D435_848 = Intrinsics(848, 480, 427.0, 427.0, 422.0, 234.0)  # REFERENCE.md


def camera_rays_world(
    pose: np.ndarray,
    mount: CameraMount,
    intr: Intrinsics,
    attitude: tuple[float, float] = LEVEL,
) -> tuple[np.ndarray, np.ndarray]:
    """World origin (3,) and per-pixel directions (H, W, 3) with unit camera z component, of
    the camera on a body at pose (x, y, z, yaw) and attitude (roll, pitch)."""
    v, u = np.mgrid[0 : intr.height, 0 : intr.width].astype(float)
    ray_c = back_project(u, v, np.ones_like(u), intr.array)
    to_world = rot_rpy(attitude[0], attitude[1], pose[3])
    origin = to_world @ mount.origin + pose[:3]
    ends = camera_to_body(ray_c, mount) @ to_world.T + pose[:3]  # each ray's point at z_c = 1
    return origin, ends - origin


def render_depth(
    pose: np.ndarray,
    mount: CameraMount,
    intr: Intrinsics,
    boxes: tuple[Box, ...] = (),
    min_range_m: float = 0.17,
    max_range_m: float = 3.0,
    scale_m: float = 0.001,
    attitude: tuple[float, float] = LEVEL,
) -> np.ndarray:
    """uint16 depth image (counts of scale_m) of floor + boxes from body pose (x, y, z, yaw)
    and attitude (roll, pitch)."""
    origin, d = camera_rays_world(np.asarray(pose, float), mount, intr, attitude)
    d = np.where(np.abs(d) < _EPS, _EPS, d)
    with np.errstate(invalid="ignore"):
        depth = np.where(d[..., 2] < 0, -origin[2] / d[..., 2], np.inf)  # floor z = 0
    for box in boxes:
        lo = np.asarray(box.center) - np.asarray(box.size) / 2 - origin
        hi = lo + np.asarray(box.size)
        t1, t2 = lo / d, hi / d
        near = np.minimum(t1, t2).max(axis=-1)
        far = np.maximum(t1, t2).min(axis=-1)
        hit = (near <= far) & (near > 0)
        depth = np.where(hit, np.minimum(depth, near), depth)
    out = np.where((depth >= min_range_m) & (depth <= max_range_m), depth / scale_m, 0.0)
    return np.round(out).astype(np.uint16)
