"""Planar rigid transforms: a pose (x, y, yaw) maps body points to the world,
p_w = R(yaw) p_b + (x, y) (README.md, "Planar transforms").
"""

from __future__ import annotations

import numpy as np


def rot2(angle: float) -> np.ndarray:
    """2x2 rotation by `angle` (rad, counter-clockwise)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def to_world(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n, 2) body-frame points (m) -> world, with the planar pose (x, y m, yaw rad)."""
    return points @ rot2(pose[2]).T + pose[:2]


def to_body(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n, 2) world points -> body frame (the inverse of `to_world`)."""
    return (points - pose[:2]) @ rot2(pose[2])


def move_rigidly(points: np.ndarray, old_pose: np.ndarray, new_pose: np.ndarray) -> np.ndarray:
    """(n, 2) world points carried along when a pose moves from `old_pose` to `new_pose`
    (x, y, yaw): their body-frame coordinates stay the same."""
    return to_world(new_pose, to_body(old_pose, points))
