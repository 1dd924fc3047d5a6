"""The height search as plain Python loops: the references that the vectorised search in
`search` is tested against, and the baselines of the benchmark. Both give the same result as
`search.terrain_heights` (per foothold the newest snapshot with a crossing, the first crossing
from above in the candidate sweep, unless it is a shadow's edge).

`terrain_heights_plain_loop` is the vectorised algorithm itself with its snapshot, foothold
and candidate axes turned into Python `for` loops: every candidate of every foothold in every
snapshot is projected, sampled and compared with the same helpers (`frames`, `depth`) and
numpy operations as `search.crossing_heights`, on one element at a time; the highest hidden
candidate and its bracket are picked, and then the newest snapshot with a crossing, only
after the whole sweep, as there. It is the same query written as a plain loop over the
candidate heights: the benchmark's `plain_loop`.

`terrain_heights_scalar` is the strongest pure-Python baseline: written from the paper's
printed equations with scalar `math` (eq. 11 with its Y_B sign corrected, eq. 12 with HL and
theta_HL, eq. 13; the body's tilt written out), not from the matrix form in `frames`, so the
two implementations check each other; per foothold it takes the snapshots newest first and the
candidates from the top down and stops at the first crossing, so it evaluates only a fraction
of the candidates.
"""

from __future__ import annotations

import math

import numpy as np

from services.height.depth import bilinear_spread, sample_bilinear
from services.height.frames import (
    CameraMount,
    body_to_camera,
    camera_to_body,
    project,
    tilt_rotation,
    world_to_snapshot_body,
)
from services.height.ring import Snapshots
from services.height.search import Heights, _lerp, mixed_pixel, shadow_edge


def terrain_heights_plain_loop(
    world_xy: np.ndarray, snaps: Snapshots, mount: CameraMount, candidates: np.ndarray
) -> Heights:
    """search.terrain_heights with every axis a Python loop (no early exit)."""
    n_snap, n_feet = len(snaps), len(world_xy)
    out = Heights.unknown(n_feet)
    if n_snap == 0 or n_feet == 0:
        return out
    z_body = [[0.0] * n_feet for _ in range(n_snap)]
    found = [[False] * n_feet for _ in range(n_snap)]
    for i in range(n_snap):
        for f in range(n_feet):
            z_body[i][f], found[i][f] = _crossing_plain(world_xy[f], snaps, i, mount, candidates)
    for f in range(n_feet):
        newest = -1
        for i in range(n_snap):  # all of them, the newest with a crossing wins
            if found[i][f]:
                newest = i
        if newest >= 0:
            out.height[f] = z_body[newest][f] + snaps.pose[newest, 2]  # eq. 14
            out.valid[f] = True
            out.seq[f] = snaps.seq[newest]
            out.stamp[f] = snaps.stamp[newest]
    return out


def _crossing_plain(
    world_xy: np.ndarray, snaps: Snapshots, i: int, mount: CameraMount, candidates: np.ndarray
) -> tuple[float, bool]:
    """Body height of the first crossing from above over one foothold in snapshot i, and
    whether there is one: search.crossing_heights for one (snapshot, foothold) pair."""
    _, rows, cols = snaps.depth.shape
    flat = snaps.depth.reshape(-1)
    xy = world_to_snapshot_body(world_xy, snaps.pose[i])  # eq. 11, (2,)
    tilt = tilt_rotation(snaps.attitude[i])
    k = len(candidates)
    ok, residual, measured, spread = [False] * k, [0.0] * k, [0.0] * k, [0.0] * k
    x_c, y_c = [0.0] * k, [0.0] * k
    j = -1  # the highest hidden candidate so far
    for c in range(k):
        body = tilt.T @ np.array([xy[0], xy[1], candidates[c]])  # P_B = R_t^T P_L
        cam = body_to_camera(body, mount)  # eq. 12, (3,)
        with np.errstate(divide="ignore", invalid="ignore"):  # z_c <= 0 is masked below
            u, v = project(cam, snaps.intrinsics[i])
        counts, valid = sample_bilinear(flat, cols, rows, i, u, v)
        ok[c] = bool(valid) and cam[2] > 0
        measured[c] = counts * snaps.scale_m[i]
        spread[c] = bilinear_spread(flat, cols, rows, i, u, v) * snaps.scale_m[i]
        residual[c] = measured[c] - cam[2]
        x_c[c], y_c[c] = cam[0], cam[1]
        if ok[c] and residual[c] < 0:
            j = c
    if not (0 <= j < k - 1 and ok[j + 1]):  # r_j < 0 <= r_j+1 with both valid, or none
        return 0.0, False
    jump, step = residual[j + 1] - residual[j], candidates[j + 1] - candidates[j]
    if shadow_edge(jump, measured[j], candidates[j], step, mount.origin[2]):
        return 0.0, False
    fy = snaps.intrinsics[i][1]
    if any(
        mixed_pixel(spread[c], measured[c], candidates[j], mount.origin[2], fy) for c in (j, j + 1)
    ):
        return 0.0, False
    t = residual[j] / (residual[j] - residual[j + 1])
    crossing = np.array(  # measured = predicted z_c at the crossing
        [
            _lerp(x_c[j], x_c[j + 1], t),
            _lerp(y_c[j], y_c[j + 1], t),
            _lerp(measured[j], measured[j + 1], t),
        ]
    )
    return float(tilt[2] @ camera_to_body(crossing, mount)), True  # eq. 13's z, P_L = R_t P_B


def terrain_heights_scalar(
    world_xy: np.ndarray, snaps: Snapshots, mount: CameraMount, candidates: np.ndarray
) -> Heights:
    """Same result as search.terrain_heights: scalar math, first crossing, early exit."""
    out = Heights.unknown(len(world_xy))
    for f, (x_w, y_w) in enumerate(world_xy.tolist()):
        for i in reversed(range(len(snaps))):
            x_s, y_s, z_s, psi = snaps.pose[i].tolist()
            # eq. 11 as printed, with atan2 and the sign of the Y_w term corrected
            phi, r_s = math.atan2(y_s, x_s), math.hypot(x_s, y_s)
            x_b = x_w * math.cos(-psi) - y_w * math.sin(-psi) - math.cos(phi - psi) * r_s
            y_b = x_w * math.sin(-psi) + y_w * math.cos(-psi) - math.sin(phi - psi) * r_s
            roll, pitch = snaps.attitude[i].tolist()
            z_b = _crossing(x_b, y_b, roll, pitch, snaps, i, mount, candidates)
            if z_b is not None:
                out.height[f] = z_b + z_s  # eq. 14
                out.valid[f] = True
                out.seq[f] = snaps.seq[i]
                out.stamp[f] = snaps.stamp[i]
                break
    return out


def _crossing(
    x_l: float,
    y_l: float,
    roll: float,
    pitch: float,
    snaps: Snapshots,
    i: int,
    mount: CameraMount,
    candidates: np.ndarray,
) -> float | None:
    """Level-frame height of the first crossing from above on the line over (x_l, y_l), or
    None; the body at (roll, pitch)."""
    th, li = mount.tilt_rad, mount.left_imager_m
    hl = math.hypot(mount.height_m, mount.forward_m)
    th_hl = math.atan2(mount.height_m, mount.forward_m)
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    fx, fy, cx, cy = snaps.intrinsics[i].tolist()
    image, scale = snaps.depth[i], float(snaps.scale_m[i])
    above = None  # (residual, x_c, y_c, measured, h) of the candidate just above, if valid
    for h_l in reversed(candidates.tolist()):
        # into the tilted body, P_B = (Ry(pitch) Rx(roll))^T P_L, written out
        x_b = cp * x_l - sp * h_l
        y_b = sp * sr * x_l + cr * y_l + cp * sr * h_l
        h = sp * cr * x_l - sr * y_l + cp * cr * h_l
        # eq. 12 as printed
        x_c = -y_b + li
        y_c = math.cos(math.pi / 2 + th) * x_b - math.sin(math.pi / 2 + th) * h
        y_c += hl * math.sin(th_hl + th)
        z_c = math.sin(math.pi / 2 + th) * x_b + math.cos(math.pi / 2 + th) * h
        z_c -= hl * math.cos(th_hl + th)
        sample = _bilinear(image, fx * x_c / z_c + cx, fy * y_c / z_c + cy) if z_c > 0 else None
        if sample is None:
            above = None
            continue
        measured, spread = sample[0] * scale, sample[1] * scale
        residual = measured - z_c
        if residual >= 0:
            above = (residual, x_c, y_c, measured, h_l, spread)
            continue
        if above is None:
            return None
        r1, x1, y1, m1, h1, s1 = above
        if shadow_edge(r1 - residual, measured, h_l, h1 - h_l, mount.height_m):
            return None
        if mixed_pixel(spread, measured, h_l, mount.height_m, fy) or mixed_pixel(
            s1, m1, h_l, mount.height_m, fy
        ):
            return None
        t = residual / (residual - r1)
        x_x, y_x = x_c + t * (x1 - x_c), y_c + t * (y1 - y_c)
        z_x = measured + t * (m1 - measured)
        # eq. 13 as printed, and the x, y rows of the same inverse of eq. 12
        z_b = (
            math.sin(-math.pi / 2 - th) * y_x
            + math.cos(-math.pi / 2 - th) * z_x
            + hl * (math.sin(th_hl))
        )
        x_b = hl * math.cos(th_hl) - math.sin(th) * y_x + math.cos(th) * z_x
        y_b = li - x_x
        return -sp * x_b + cp * sr * y_b + cp * cr * z_b  # the level frame's z, P_L = R_t P_B
    return None


def _bilinear(image: np.ndarray, u: float, v: float) -> tuple[float, int] | None:
    """Bilinear depth counts at (u, v) and the spread (counts, largest less smallest) of the
    four pixels it blends; None outside the image or next to a 0 pixel."""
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
    corners = (d00, d01, d10, d11)
    return top + fv * (bottom - top), max(corners) - min(corners)
