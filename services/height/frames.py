r"""Frames of the height search: world -> snapshot body (eq. 11) -> camera (eq. 12) -> pixel,
and pixel + depth -> camera -> body height (eq. 13).

Camera frame (RealSense): x right, y down (image v), z along the optical axis; depth is z_c.
Pixel coordinates: u right, v down, integer values at pixel centres; u = fx x/z + cx.

Side view of the mount (body frame x forward, z up): the depth origin O is L = forward_m ahead
of and H = height_m above the body origin; the optical axis is t = tilt_deg below horizontal.

        z_B ^
            |        O _________ horizontal        camera axes in body coordinates:
            |       /|\    t                        x_c = ( 0,     -1,  0     )  right = -y_B
            |  y_c /  |  \                          y_c = (-sin t,  0, -cos t )  image down
          H |     v   |   v z_c                     z_c = ( cos t,  0, -sin t )  optical axis
            |         |
     -------o---------+--------> x_B               R = [x_c y_c z_c] maps camera -> body:
       body origin    L                            p_c = R^T (P_B - O),  P_B = O + R p_c

The depth origin is the left imager, L_I = left_imager_m to the LEFT of the body centre line,
O = (L, L_I, H). Expanded (h = Z_B, the body-frame height of the point):

    x_c = -Y_B + L_I
    y_c = -sin t (X_B - L) - cos t (h - H)
    z_c =  cos t (X_B - L) - sin t (h - H)

This is the paper's eq. 12 term by term: cos(pi/2 + t) = -sin t, sin(pi/2 + t) = cos t and,
with HL cos(theta_HL) = L and HL sin(theta_HL) = H (HL = sqrt(H^2 + L^2), theta_HL = atan(H/L)),
HL sin(theta_HL + t) = H cos t + L sin t and HL cos(theta_HL + t) = L cos t - H sin t. The
printed eq. 12 is right as it stands, read with these conventions: its h is the body-frame
height (about -body_height on flat ground, not the world height), its y_c points down, and
its +L_I puts the depth origin left of the centre line. Eq. 13 is the z row of P_B = O + R p_c:

    Z_B = H - cos t y_c - sin t z_c = sin(-pi/2 - t) y_c + cos(-pi/2 - t) z_c + HL sin(theta_HL)

The paper takes the body level (the tilt controller's job, sec. 3.4), its snapshot pose
(x, y, z, yaw). It is not quite level while walking over obstacles: a 3 deg pitch at a
snapshot moves the height of a foothold 0.4 m ahead by 20 mm. Decision: a snapshot also
carries the body's roll and pitch (the IMU's), eq. 11 gives the foothold in the LEVEL frame
(the body frame of a level body: heading x, z up) and a point goes on into the tilted body by
P_B = R_t^T P_L, R_t = Ry(pitch) Rx(roll) (`tilt_rotation`), then eq. 12; back from eq. 13's
side, P_L = R_t P_B. A level body has R_t = I: the paper's equations exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.config import Camera


@dataclass(frozen=True)
class CameraMount:
    """Where the depth origin sits on the body and how it is tilted (config section camera)."""

    forward_m: float
    height_m: float
    tilt_rad: float
    left_imager_m: float

    @classmethod
    def from_config(cls, cam: Camera) -> CameraMount:
        return cls(cam.forward_m, cam.height_m, float(np.radians(cam.tilt_deg)), cam.left_imager_m)

    @property
    def origin(self) -> np.ndarray:
        """(3,) depth origin O in the body frame."""
        return np.array([self.forward_m, self.left_imager_m, self.height_m])

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) camera -> body rotation R; its columns are the camera axes in the body."""
        c, s = np.cos(self.tilt_rad), np.sin(self.tilt_rad)
        return np.array([[0.0, -s, c], [-1.0, 0.0, 0.0], [0.0, -c, -s]])


def world_to_snapshot_body(world_xy: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World (x, y) -> body frame of a snapshot (paper eq. 11, signs derived).

    pose (..., >= 4) is the snapshot body pose (x, y, z, yaw) in the world; world_xy (..., 2)
    broadcasts against it. The body frame is the world frame turned by yaw psi about +z and
    moved to T = (x_s, y_s), so P_w = T + Rz(psi) P_B and P_B = Rz(-psi) (P_w - T):

             Y_w ^     x_B
                 |    /          X_B =  cos psi dx + sin psi dy
                 |   /  psi      Y_B = -sin psi dx + cos psi dy,   (dx, dy) = P_w - T
                 |  T ------
                 +-------------> X_w

    The paper's X_B is this (its cos(atan(y_s/x_s) - psi) sqrt(x_s^2 + y_s^2) is
    x_s cos psi + y_s sin psi, with atan2 for the quadrant); its Y_B prints
    `- Y_w cos(-psi)` where `+ Y_w cos psi` is right (else a point left of the body lands right).
    """
    d = world_xy - pose[..., :2]
    c, s = np.cos(pose[..., 3]), np.sin(pose[..., 3])
    return np.stack([c * d[..., 0] + s * d[..., 1], c * d[..., 1] - s * d[..., 0]], axis=-1)


def tilt_rotation(attitude: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation R_t = Ry(pitch) Rx(roll) from the body frame of a body at
    attitude (..., 2) = (roll, pitch) into the level frame: P_L = R_t P_B (module docstring;
    the z-y-x convention of shared.geometry.rot_rpy without the yaw)."""
    roll, pitch = attitude[..., 0], attitude[..., 1]
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    zero = np.zeros_like(cr)
    rows = [[cp, sp * sr, sp * cr], [zero, cr, -sr], [-sp, cp * sr, cp * cr]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def body_to_camera(points_b: np.ndarray, mount: CameraMount) -> np.ndarray:
    """(..., 3) body-frame points -> camera frame, p_c = R^T (P_B - O) (paper eq. 12)."""
    return (points_b - mount.origin) @ mount.rotation


def camera_to_body(points_c: np.ndarray, mount: CameraMount) -> np.ndarray:
    """(..., 3) camera-frame points -> body frame, P_B = O + R p_c; its z is eq. 13."""
    return points_c @ mount.rotation.T + mount.origin


def camera_to_body_height(y_c: np.ndarray, z_c: np.ndarray, mount: CameraMount) -> np.ndarray:
    """Body-frame height of camera points (paper eq. 13): Z_B = H - cos t y_c - sin t z_c."""
    return mount.height_m - np.cos(mount.tilt_rad) * y_c - np.sin(mount.tilt_rad) * z_c


def project(points_c: np.ndarray, intrinsics: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection of (..., 3) camera points to pixels (u, v); intrinsics (..., 4) =
    (fx, fy, cx, cy) broadcast against the points. Valid for z_c > 0 only (the caller masks)."""
    fx, fy, cx, cy = np.moveaxis(intrinsics, -1, 0)
    z = points_c[..., 2]
    return fx * points_c[..., 0] / z + cx, fy * points_c[..., 1] / z + cy


def back_project(
    u: np.ndarray, v: np.ndarray, depth: np.ndarray, intrinsics: np.ndarray
) -> np.ndarray:
    """Pixels (u, v) with perpendicular depth z_c -> (..., 3) camera points (inverse pinhole)."""
    fx, fy, cx, cy = np.moveaxis(intrinsics, -1, 0)
    return np.stack([(u - cx) * depth / fx, (v - cy) * depth / fy, depth], axis=-1)
