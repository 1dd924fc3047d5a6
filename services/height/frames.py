"""Frames of the height search: world -> snapshot level frame (eq. 11) -> tilted body ->
camera (eq. 12) -> pixel, and pixel + depth -> camera -> body height (eq. 13).

Camera frame (RealSense): x right, y down (image v), z along the optical axis; depth is z_c.
Mount, eq. 12 term by term, the tilted body: README.md, "Body -> camera -> pixel".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.config import Camera


@dataclass(frozen=True)
class CameraMount:
    """Where the depth origin sits on the body and how it is tilted (config section camera)."""

    forward_m: float  # m, L: ahead of the body origin
    height_m: float  # m, H: above the body origin
    tilt_rad: float  # rad, t: optical axis below horizontal
    left_imager_m: float  # m, L_I: left of the body centre line

    @classmethod
    def from_config(cls, cam: Camera) -> CameraMount:
        return cls(cam.forward_m, cam.height_m, float(np.radians(cam.tilt_deg)), cam.left_imager_m)

    @property
    def origin(self) -> np.ndarray:
        """(3,) depth origin O = (L, L_I, H) in the body frame (m)."""
        return np.array([self.forward_m, self.left_imager_m, self.height_m])

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) camera -> body rotation R; its columns are the camera axes in the body."""
        c, s = np.cos(self.tilt_rad), np.sin(self.tilt_rad)
        return np.array([[0.0, -s, c], [-1.0, 0.0, 0.0], [0.0, -c, -s]])


def world_to_snapshot_body(world_xy: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World (x, y) (..., 2) m -> (..., 2) m in the level frame of a snapshot body at `pose`
    (..., >= 4) = world (x, y, z m, yaw rad), broadcast: P_B = Rz(-yaw) (P_w - (x, y)) (paper
    eq. 11 with its Y_B sign corrected; README.md, "World -> snapshot body")."""
    d = world_xy - pose[..., :2]
    c, s = np.cos(pose[..., 3]), np.sin(pose[..., 3])
    return np.stack([c * d[..., 0] + s * d[..., 1], c * d[..., 1] - s * d[..., 0]], axis=-1)


def tilt_rotation(attitude: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation R_t = Ry(pitch) Rx(roll) from the body frame of a body at
    `attitude` (..., 2) = (roll, pitch) rad into the level frame: P_L = R_t P_B (the z-y-x
    convention of shared.geometry.rot_rpy without the yaw; README.md, "A tilted body")."""
    roll, pitch = attitude[..., 0], attitude[..., 1]
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    zero = np.zeros_like(cr)
    rows = [[cp, sp * sr, sp * cr], [zero, cr, -sr], [-sp, cp * sr, cp * cr]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def body_to_camera(points_b: np.ndarray, mount: CameraMount) -> np.ndarray:
    """(..., 3) body-frame points (m) -> camera frame (m), p_c = R^T (P_B - O) (eq. 12)."""
    return (points_b - mount.origin) @ mount.rotation


def camera_to_body(points_c: np.ndarray, mount: CameraMount) -> np.ndarray:
    """(..., 3) camera-frame points (m) -> body frame (m), P_B = O + R p_c; its z is eq. 13."""
    return points_c @ mount.rotation.T + mount.origin


def camera_to_body_height(y_c: np.ndarray, z_c: np.ndarray, mount: CameraMount) -> np.ndarray:
    """Body-frame height (m) of camera points (y_c, z_c) (m), eq. 13:
    Z_B = H - cos t y_c - sin t z_c."""
    return mount.height_m - np.cos(mount.tilt_rad) * y_c - np.sin(mount.tilt_rad) * z_c


def project(points_c: np.ndarray, intrinsics: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection of (..., 3) camera points (m) to pixels (u, v) (px), u = fx x / z +
    cx; `intrinsics` (..., 4) = (fx, fy, cx, cy) px, broadcast. Valid for z_c > 0 only (the
    caller masks)."""
    fx, fy, cx, cy = np.moveaxis(intrinsics, -1, 0)
    z = points_c[..., 2]
    return fx * points_c[..., 0] / z + cx, fy * points_c[..., 1] / z + cy


def back_project(
    u: np.ndarray, v: np.ndarray, depth: np.ndarray, intrinsics: np.ndarray
) -> np.ndarray:
    """Pixels (u, v) (px) with perpendicular depth z_c (m) -> (..., 3) camera points (m), the
    inverse pinhole; `intrinsics` as in `project`."""
    fx, fy, cx, cy = np.moveaxis(intrinsics, -1, 0)
    return np.stack([(u - cx) * depth / fx, (v - cy) * depth / fy, depth], axis=-1)
