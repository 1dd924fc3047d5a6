"""Foothold prediction (paper eqs. 6-10): where the swinging feet will land, in the world.

Two support feet are known in both frames: in the body frame (the planner places them) and in
the world (where they were put down). They fix a 2-D rigid transform, built through the
paper's auxiliary frame L: origin at the origin foot, x axis toward the axis foot.

      body frame                              world frame
        x ^    o 1                              y ^         k (predicted)
          |            o k (touchdown)            |     o 5 .'
    5 o   |                                       |    /  .'
      \\   |                                       |   / psi_LW
       \\  | psi_LB                                 |  o 3 (origin)
  y <---\\-+                                        +----------> x
         o 3 (origin)

    psi_LB = atan2(dy, dx) of (axis - origin) in the body frame            (eq. 6)
    [x_k, y_k]_L = R(-psi_LB) [dx_k, dy_k]_B, offsets from the origin foot (eq. 7)
    psi_LW = atan2(dy, dx) of (axis - origin) in the world                 (eq. 8)
    [dx_k, dy_k]_w = R(psi_LW) [x_k, y_k]_L                                (eq. 9)
    [x_k, y_k]_w = [dx_k, dy_k]_w + origin_w                               (eq. 10)

Decision (PAPER_NOTES **open**): the paper's tan(psi) = dx/dy measures from the y axis while
its rotation matrices assume the x axis; we measure both angles with atan2(dy, dx) from +x.

Frame feet: origin 3, axis 5 when 1, 3, 5 support (predicts 2, 4, 6); origin 2, axis 6 when
2, 4, 6 support (predicts 1, 3, 5). The body-frame positions are those at the moment of the
touchdown: the support feet at the end of their support, the swing feet at their touchdown
points (both in the same, future, body frame).
"""

from __future__ import annotations

import numpy as np

from services.planner.plane import rot2
from shared.geometry import TRIPOD_A, TRIPOD_B

FRAME_FEET: dict[tuple[int, ...], tuple[int, int]] = {TRIPOD_A: (3, 5), TRIPOD_B: (2, 6)}


def frame_feet(support_legs: tuple[int, ...]) -> tuple[int, int]:
    """(origin, axis) leg ids of the auxiliary frame for this support tripod."""
    return FRAME_FEET[tuple(support_legs)]


def auxiliary_angle(origin_xy: np.ndarray, axis_xy: np.ndarray) -> float:
    """Angle of the auxiliary frame's x axis, origin foot -> axis foot (eqs. 6 and 8)."""
    d = np.asarray(axis_xy) - np.asarray(origin_xy)
    return float(np.arctan2(d[1], d[0]))


def predict_footholds(
    origin_body: np.ndarray,
    axis_body: np.ndarray,
    origin_world: np.ndarray,
    axis_world: np.ndarray,
    feet_body: np.ndarray,
) -> np.ndarray:
    """(n, 2) world positions of body-frame points `feet_body` (eqs. 6-10)."""
    psi_lb = auxiliary_angle(origin_body, axis_body)
    psi_lw = auxiliary_angle(origin_world, axis_world)
    in_aux = (feet_body - origin_body) @ rot2(-psi_lb).T  # eq. 7
    return in_aux @ rot2(psi_lw).T + origin_world  # eqs. 9 and 10
