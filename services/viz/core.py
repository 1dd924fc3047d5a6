"""What the viz shows, as plain numbers: the frame tree of the robot (world, body, every leg
link, the camera), the leg skeleton and the body pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.config import RobotConfig
from shared.geometry import N_LEGS, HipFrames, hip_positions, hip_yaws, leg_fk
from shared.messages import FootTargets, Imu, LpsFix

WORLD, BODY, CAMERA, CAMERA_OPTICAL = "world", "body", "camera", "camera_optical"
LINKS = ("hip", "coxa", "femur", "tibia", "foot")
JOINTS = ("coxa", "femur", "tibia")
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Frame:
    """`child` in `parent`: translation (m) and rotation (quaternion x y z w)."""

    parent: str
    child: str
    translation: np.ndarray
    rotation: np.ndarray


def link_frame(leg: int, link: str) -> str:
    return f"leg{leg}_{link}"


def joint_names() -> list[str]:
    """The 18 joints in bus order: legs 1..6 x (coxa, femur, tibia)."""
    return [f"leg{leg}_{j}" for leg in range(1, N_LEGS + 1) for j in JOINTS]


def quat_axis(axis: int, angle: float) -> np.ndarray:
    """Rotation by `angle` (rad) about x (0), y (1) or z (2)."""
    q = IDENTITY.copy()
    q[axis], q[3] = np.sin(angle / 2), np.cos(angle / 2)
    return q


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product: rotation `b` first, then `a`."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def quat_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), as `shared.geometry.rot_rpy`."""
    return quat_mul(quat_axis(2, yaw), quat_mul(quat_axis(1, pitch), quat_axis(0, roll)))


def body_frame(position: np.ndarray, rpy: np.ndarray) -> Frame:
    return Frame(WORLD, BODY, np.asarray(position, float), quat_rpy(*rpy))


def leg_frames(cfg: RobotConfig, joints18: np.ndarray) -> list[Frame]:
    """body -> hip (mount yaw) -> coxa (q1 about z) -> femur (-q2 about y: positive lifts)
    -> tibia (-q3 about y) -> foot tip, the chain of `shared.geometry.leg_fk`."""
    leg = cfg.leg
    hips, yaws = hip_positions(cfg), hip_yaws(cfg)
    q = np.asarray(joints18, float).reshape(N_LEGS, 3)
    frames = []
    for i in range(N_LEGS):
        hip, coxa, femur, tibia, foot = (link_frame(i + 1, link) for link in LINKS)
        frames += [
            Frame(BODY, hip, hips[i], quat_axis(2, yaws[i])),
            Frame(hip, coxa, np.zeros(3), quat_axis(2, q[i, 0])),
            Frame(
                coxa, femur, np.array([leg.coxa_m, 0.0, leg.coxa_drop_m]), quat_axis(1, -q[i, 1])
            ),
            Frame(femur, tibia, np.array([leg.femur_m, 0.0, 0.0]), quat_axis(1, -q[i, 2])),
            Frame(tibia, foot, np.array([leg.tibia_m, 0.0, 0.0]), IDENTITY),
        ]
    return frames


def camera_frames(cfg: RobotConfig) -> list[Frame]:
    """The depth camera on the body, tilted down, and its optical frame (z forward, x right,
    y down) that images are drawn in."""
    cam = cfg.camera
    mount = np.array([cam.forward_m, 0.0, cam.height_m])
    return [
        Frame(BODY, CAMERA, mount, quat_axis(1, np.radians(cam.tilt_deg))),
        Frame(CAMERA, CAMERA_OPTICAL, np.zeros(3), quat_rpy(-np.pi / 2, 0.0, -np.pi / 2)),
    ]


def leg_points(cfg: RobotConfig, joints18: np.ndarray) -> np.ndarray:
    """(6, 4, 3) body-frame hip, femur axis, knee and foot tip of each leg."""
    leg = cfg.leg
    q = np.asarray(joints18, float).reshape(N_LEGS, 3)
    q1, q2 = q[:, 0], q[:, 1]
    femur_axis = np.stack(
        [leg.coxa_m * np.cos(q1), leg.coxa_m * np.sin(q1), np.full(N_LEGS, leg.coxa_drop_m)], -1
    )
    reach = leg.coxa_m + leg.femur_m * np.cos(q2)
    knee = np.stack(
        [reach * np.cos(q1), reach * np.sin(q1), leg.coxa_drop_m + leg.femur_m * np.sin(q2)], -1
    )
    in_leg = [np.zeros((N_LEGS, 3)), femur_axis, knee, leg_fk(cfg, q)]
    hips = HipFrames.of(cfg)  # once, not per point set
    return np.stack([hips.to_body(p) for p in in_leg], axis=1)


def body_pose(
    feet: FootTargets | None, imu: Imu | None, lps: LpsFix | None
) -> tuple[np.ndarray, np.ndarray] | None:
    """World position and roll, pitch, yaw of the body, as the robot knows it: the planner's
    estimate (control/feet), else the LPS fix with the IMU yaw; roll and pitch from the IMU."""
    roll, pitch = (imu.roll, imu.pitch) if imu is not None else (0.0, 0.0)
    if feet is not None:
        return feet.body_pose[:3].copy(), np.array([roll, pitch, feet.body_pose[3]])
    if lps is not None and lps.valid and imu is not None:
        return lps.position.copy(), np.array([roll, pitch, imu.yaw])
    return None
