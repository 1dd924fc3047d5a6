"""Foothold prediction (paper eqs. 6-10): where the swinging feet will land, in the world.

Two support feet (origin, axis) known in the body frame and the world fix a 2-D rigid
transform through the paper's auxiliary frame L; both angles are atan2(dy, dx) from +x.
Derivation and frame diagram: README.md, "Foothold prediction".
"""

from __future__ import annotations

import numpy as np

from services.planner.plane import rot2
from shared.geometry import TRIPOD_A, TRIPOD_B

FRAME_FEET: dict[tuple[int, ...], tuple[int, int]] = {TRIPOD_A: (3, 5), TRIPOD_B: (2, 6)}


def frame_feet(support_legs: tuple[int, ...]) -> tuple[int, int]:
    """(origin, axis) leg ids of the auxiliary frame for this support tripod: (3, 5) for
    1, 3, 5, (2, 6) for 2, 4, 6 (sec. 3.1.2)."""
    return FRAME_FEET[tuple(support_legs)]


def auxiliary_angle(origin_xy: np.ndarray, axis_xy: np.ndarray) -> float:
    """Angle (rad, CCW from +x) of the auxiliary frame's x axis, from the origin foot to the
    axis foot, (2,) m each in one frame (eq. 6 in the body, eq. 8 in the world)."""
    d = np.asarray(axis_xy) - np.asarray(origin_xy)
    return float(np.arctan2(d[1], d[0]))


def predict_footholds(
    origin_body: np.ndarray,
    axis_body: np.ndarray,
    origin_world: np.ndarray,
    axis_world: np.ndarray,
    feet_body: np.ndarray,
) -> np.ndarray:
    """(n, 2) world positions (m) of the body-frame points `feet_body` (n, 2), given the
    origin and axis feet in both frames (eqs. 6-10)."""
    psi_lb = auxiliary_angle(origin_body, axis_body)
    psi_lw = auxiliary_angle(origin_world, axis_world)
    in_aux = (feet_body - origin_body) @ rot2(-psi_lb).T  # eq. 7
    return in_aux @ rot2(psi_lw).T + origin_world  # eqs. 9 and 10


def world_yaw(
    origin_body: np.ndarray,
    axis_body: np.ndarray,
    origin_world: np.ndarray,
    axis_world: np.ndarray,
) -> float:
    """Yaw (rad) of the body frame in the world that `predict_footholds` applies: eq. 8's
    angle less eq. 6's (a world vector v is v @ rot2(yaw) in the body frame)."""
    return auxiliary_angle(origin_world, axis_world) - auxiliary_angle(origin_body, axis_body)
