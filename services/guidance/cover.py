"""What the camera covers of the footholds ahead: the widest crab angle at which every foot
lands on ground a kept depth snapshot has seen (the "look where you walk" rule,
docs/architecture.md). Pure numpy, from the config's camera mount and the neutral feet.

Steady walking at crab angle psi (direction d = (cos psi, sin psi), body frame) with the full
step S_s: the body moves S_s per step, snapshots are taken at every touchdown and the newest
`camera.snapshots` are kept (the paper's six). A swing requested at touchdown lands at
N + S_s/2 d in the body frame of its own touchdown, S_s further on: N + 1.5 S_s d from the
body now, and N + (1.5 + k) S_s d from the body of the snapshot k steps old. A foothold is
covered when one of those points is in the camera's view of the ground.
"""

from __future__ import annotations

import math

import numpy as np

from shared.config import Camera

ANGLE_STEP_DEG = 1.0  # deg: resolution of the covered crab angle


def ground_in_view(points_body: np.ndarray, cam: Camera) -> np.ndarray:
    """(n,) bool: each of the (n, 3) body-frame points (m) is in the image with a depth in
    [min_range_m, max_range_m] (eq. 12's mount: the optical axis `tilt_deg` below body +x,
    image x to the body's right, image y down)."""
    t = math.radians(cam.tilt_deg)
    rel = points_body - np.array([cam.forward_m, cam.left_imager_m, cam.height_m])
    depth = math.cos(t) * rel[:, 0] - math.sin(t) * rel[:, 2]
    right, down = -rel[:, 1], -math.sin(t) * rel[:, 0] - math.cos(t) * rel[:, 2]
    ahead = depth > 0.0
    safe = np.where(ahead, depth, 1.0)
    u = cam.fx_px * right / safe + cam.cx_px
    v = cam.fy_px * down / safe + cam.cy_px
    in_image = (u >= 0.0) & (u <= cam.width_px - 1) & (v >= 0.0) & (v <= cam.height_px - 1)
    return ahead & in_image & (depth >= cam.min_range_m) & (depth <= cam.max_range_m)


def footholds_seen(neutral: np.ndarray, crab: float, step_m: float, cam: Camera) -> np.ndarray:
    """(6,) bool: walking steadily at `crab` (rad) with steps of `step_m` (m), each leg's
    next foothold from its `neutral` (6, 3) body-frame foot (m) is seen by a kept snapshot."""
    d = np.array([math.cos(crab), math.sin(crab), 0.0])
    ahead = (1.5 + np.arange(cam.snapshots)) * step_m  # m, the foothold from each snapshot's body
    points = neutral[:, None, :] + ahead[None, :, None] * d
    return ground_in_view(points.reshape(-1, 3), cam).reshape(len(neutral), cam.snapshots).any(1)


def covered_crab(neutral: np.ndarray, step_m: float, cam: Camera) -> float:
    """The widest crab angle (rad, >= 0) up to which, either way, every foothold is seen
    (`footholds_seen`), in steps of ANGLE_STEP_DEG; 0 if walking straight ahead is not."""
    covered = 0.0
    for deg in np.arange(0.0, 180.0 + ANGLE_STEP_DEG / 2, ANGLE_STEP_DEG):
        psi = math.radians(float(deg))
        if not all(footholds_seen(neutral, s * psi, step_m, cam).all() for s in (1.0, -1.0)):
            break
        covered = psi
    return covered
