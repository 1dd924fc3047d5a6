"""The height search as a plain Python loop: the reference that the vectorised search in
`search` is tested against, and the baseline of the benchmark.

It is written from the paper's printed equations with scalar math (eq. 11 with its Y_B sign
corrected, eq. 12 with HL and theta_HL, eq. 13), not from the matrix form in `frames`, so
the two implementations check each other. Per foothold: the snapshots newest first, the
candidate heights from the top down, stop at the first crossing (same rules as `search`).
"""

from __future__ import annotations

import math

import numpy as np

from services.height.frames import CameraMount
from services.height.ring import Snapshots
from services.height.search import Heights


def terrain_heights_loop(
    world_xy: np.ndarray, snaps: Snapshots, mount: CameraMount, candidates: np.ndarray
) -> Heights:
    """Same result as search.terrain_heights, one candidate at a time."""
    out = Heights.unknown(len(world_xy))
    for f, (x_w, y_w) in enumerate(world_xy.tolist()):
        for i in reversed(range(len(snaps))):
            x_s, y_s, z_s, psi = snaps.pose[i].tolist()
            # eq. 11 as printed, with atan2 and the sign of the Y_w term corrected
            phi, r_s = math.atan2(y_s, x_s), math.hypot(x_s, y_s)
            x_b = x_w * math.cos(-psi) - y_w * math.sin(-psi) - math.cos(phi - psi) * r_s
            y_b = x_w * math.sin(-psi) + y_w * math.cos(-psi) - math.sin(phi - psi) * r_s
            z_b = _crossing(x_b, y_b, snaps, i, mount, candidates)
            if z_b is not None:
                out.height[f] = z_b + z_s  # eq. 14
                out.valid[f] = True
                out.seq[f] = snaps.seq[i]
                out.stamp[f] = snaps.stamp[i]
                break
    return out


def _crossing(
    x_b: float, y_b: float, snaps: Snapshots, i: int, mount: CameraMount, candidates: np.ndarray
) -> float | None:
    """Body height of the first crossing from above on the line over (x_b, y_b), or None."""
    th, li = mount.tilt_rad, mount.left_imager_m
    hl = math.hypot(mount.height_m, mount.forward_m)
    th_hl = math.atan2(mount.height_m, mount.forward_m)
    fx, fy, cx, cy = snaps.intrinsics[i].tolist()
    image, scale = snaps.depth[i], float(snaps.scale_m[i])
    above = None  # (residual, y_c, measured) of the candidate just above, if it was valid
    for h in reversed(candidates.tolist()):
        # eq. 12 as printed
        x_c = -y_b + li
        y_c = math.cos(math.pi / 2 + th) * x_b - math.sin(math.pi / 2 + th) * h
        y_c += hl * math.sin(th_hl + th)
        z_c = math.sin(math.pi / 2 + th) * x_b + math.cos(math.pi / 2 + th) * h
        z_c -= hl * math.cos(th_hl + th)
        counts = _bilinear(image, fx * x_c / z_c + cx, fy * y_c / z_c + cy) if z_c > 0 else None
        if counts is None:
            above = None
            continue
        measured = counts * scale
        residual = measured - z_c
        if residual >= 0:
            above = (residual, y_c, measured)
            continue
        if above is None:
            return None
        r1, y1, m1 = above
        t = residual / (residual - r1)
        y_x, z_x = y_c + t * (y1 - y_c), measured + t * (m1 - measured)
        # eq. 13 as printed
        return (
            math.sin(-math.pi / 2 - th) * y_x
            + math.cos(-math.pi / 2 - th) * z_x
            + hl * (math.sin(th_hl))
        )
    return None


def _bilinear(image: np.ndarray, u: float, v: float) -> float | None:
    """Bilinear depth counts at (u, v); None outside the image or next to a 0 pixel."""
    rows, cols = image.shape
    u0, v0 = math.floor(u), math.floor(v)
    if not (0 <= u0 <= cols - 2 and 0 <= v0 <= rows - 2):
        return None
    d00, d01 = int(image[v0, u0]), int(image[v0, u0 + 1])
    d10, d11 = int(image[v0 + 1, u0]), int(image[v0 + 1, u0 + 1])
    if 0 in (d00, d01, d10, d11):
        return None
    fu, fv = u - u0, v - v0
    top = d00 + fu * (d01 - d00)
    bottom = d10 + fu * (d11 - d10)
    return top + fv * (bottom - top)
