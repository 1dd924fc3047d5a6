"""The height search (paper eqs. 11-14), vectorised: per snapshot, newest first, every foothold
it still has to answer x every candidate height in one numpy pass. Per foothold the answer is
the first crossing from above of the residual measured - predicted depth, unknown on a
shadow's edge. Derivation and diagrams:
README.md, "The search"; decisions: docs/decisions.md.
"""

from __future__ import annotations

from dataclasses import dataclass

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

SHADOW_FACTOR = 2.0  # 1: a residual jump beyond this many level-surface steps is a shadow's edge
MIXED_FACTOR = 4.5  # 1: a sample whose four pixels span more depth than this many times a
#   level surface's change a pixel blends two surfaces (`mixed_pixel`)
SKIP_MARGIN_PX = 2.0  # px: a candidate this far beyond an image border stays out whatever the
#   rounding of its projection (`may_see`)
SKIP_MIN_DEPTH_M = 0.01  # m: only a vertical this far in front of the camera is skipped


def shadow_edge(
    jump: np.ndarray, measured: np.ndarray, height: np.ndarray, dh: np.ndarray, camera_h: float
) -> np.ndarray:
    """Whether a crossing is a shadow's edge: its residual `jump` (m) between candidates `dh`
    (m) apart is over SHADOW_FACTOR times the bound (measured / (camera_h - height) + 1) dh of
    a level surface's step, with `measured` depth (m) at the lower candidate, `height` its
    level-frame z (m) and `camera_h` the depth origin's (m). Arrays broadcast (README.md)."""
    with np.errstate(divide="ignore"):  # at the camera's own height any jump is a surface
        level = (measured / np.maximum(camera_h - height, 0.0) + 1.0) * dh
    return jump > SHADOW_FACTOR * level


def mixed_pixel(
    spread: np.ndarray, measured: np.ndarray, height: np.ndarray, camera_h: float, fy: float
) -> np.ndarray:
    """Whether a sample blends two surfaces: the depth `spread` (m) of its four pixels
    (`bilinear_spread`) is over MIXED_FACTOR times measured^2 / (fy (camera_h - height)), a
    level surface's depth change a pixel (to first order) at the `measured` depth (m) with
    the depth origin `camera_h` (m) over its level-frame `height` (m), `fy` (px) the focal
    length. Behind an edge the shadow's near side is such a pixel (the top's depth beside the
    floor's far behind): its crossing is where the grazing ray passes over the edge, an upper
    bound of the hidden terrain, not a surface (README.md, "Shadows"). Arrays broadcast."""
    with np.errstate(divide="ignore"):  # at the camera's own height any spread is a surface
        level = measured * measured / (fy * np.maximum(camera_h - height, 0.0))
    return spread > MIXED_FACTOR * level


@dataclass(frozen=True)
class Sweep:
    """Candidate heights (m, snapshot level frame): from ground_m - below_m to ground_m +
    above_m, every step_m."""

    ground_m: float  # body-frame height of the ground under the snapshot (-gait.body_height_m)
    below_m: float = 0.15  # m
    above_m: float = 0.15  # m
    step_m: float = 0.003  # m

    def heights(self) -> np.ndarray:
        """(K,) candidate heights (m), ascending."""
        n = round((self.below_m + self.above_m) / self.step_m) + 1
        return np.linspace(self.ground_m - self.below_m, self.ground_m + self.above_m, n)


@dataclass(frozen=True)
class Heights:
    """Per foothold: world terrain height (0 where unknown), known or not, and the snapshot
    that gave it (sequence number -1 and stamp 0 where none)."""

    height: np.ndarray  # (F,) m, world z (eq. 14)
    valid: np.ndarray  # (F,) bool
    seq: np.ndarray  # (F,) int64 snapshot sequence number
    stamp: np.ndarray  # (F,) s, that snapshot's image stamp

    @classmethod
    def unknown(cls, n: int) -> Heights:
        return cls(np.zeros(n), np.zeros(n, bool), np.full(n, -1, np.int64), np.zeros(n))

    def split(self, n: int) -> tuple[Heights, Heights]:
        """The first `n` points and the rest."""
        head = Heights(self.height[:n], self.valid[:n], self.seq[:n], self.stamp[:n])
        return head, Heights(self.height[n:], self.valid[n:], self.seq[n:], self.stamp[n:])


def terrain_heights(
    world_xy: np.ndarray, snaps: Snapshots, mount: CameraMount, candidates: np.ndarray
) -> Heights:
    """World terrain heights (eqs. 11-14) at the (F, 2) world footholds `world_xy` (m) from the
    snapshots, each from the newest snapshot with a crossing; `candidates` (K,) m, ascending
    (`Sweep.heights`), in the snapshot level frame."""
    n_feet = len(world_xy)
    if len(snaps) == 0 or n_feet == 0:
        return Heights.unknown(n_feet)
    z_body, found = crossing_heights(world_xy, snaps, mount, candidates)
    newest = len(snaps) - 1 - np.argmax(found[::-1], axis=0)  # (F,) newest with a crossing
    ok = found.any(axis=0)
    feet = np.arange(n_feet)
    z_world = z_body[newest, feet] + snaps.pose[newest, 2]  # eq. 14
    return Heights(
        height=np.where(ok, z_world, 0.0),
        valid=ok,
        seq=np.where(ok, snaps.seq[newest], -1),
        stamp=np.where(ok, snaps.stamp[newest], 0.0),
    )


def crossing_heights(
    world_xy: np.ndarray, snaps: Snapshots, mount: CameraMount, candidates: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Level-frame terrain height (S, F) m of each foothold in the newest snapshot with a
    crossing (eq. 13's Z_B for a level body; eqs. 11-13 through `frames`), and whether a
    crossing was found there (S, F): snapshots newest first, each searched only for the
    footholds no newer one answered and that its image may see (`may_see`); the other
    entries are False (their heights are not used)."""
    n_snap, n_feet = len(snaps), len(world_xy)
    xy = world_to_snapshot_body(world_xy[None], snaps.pose[:, None])  # eq. 11, (S, F, 2)
    tilt = tilt_rotation(snaps.attitude)  # (S, 3, 3)
    crossing = np.zeros((n_snap, n_feet, 3))  # camera frame, where measured = predicted z_c
    found = np.zeros((n_snap, n_feet), bool)
    pending = np.arange(n_feet)
    for s in range(n_snap - 1, -1, -1):
        ask = pending[may_see(xy[s, pending], tilt[s], snaps, s, mount, candidates)]
        if len(ask):
            crossing[s, ask], found[s, ask] = snapshot_crossings(
                xy[s, ask], tilt[s], snaps, s, mount, candidates
            )
        pending = pending[~found[s, pending]]
        if not len(pending):
            break
    at = camera_to_body(crossing, mount)  # eq. 13 is its z
    return np.einsum("sj,sfj->sf", tilt[:, 2], at), found  # P_L = R_t P_B, its z


def _camera_points(
    xy: np.ndarray, tilt: np.ndarray, mount: CameraMount, candidates: np.ndarray
) -> np.ndarray:
    """(P, K, 3) camera-frame points (m) of the candidate heights over the (P, 2) level-frame
    points `xy` of a body tilted by `tilt` (eqs. 12)."""
    level = np.empty((len(xy), len(candidates), 3))  # candidates on the vertical over each
    level[..., :2] = xy[:, None]
    level[..., 2] = candidates
    return body_to_camera(level @ tilt, mount)  # P_B = R_t^T P_L, as rows


def may_see(
    xy: np.ndarray,
    tilt: np.ndarray,
    snaps: Snapshots,
    s: int,
    mount: CameraMount,
    candidates: np.ndarray,
) -> np.ndarray:
    """(P,) False where snapshot `s` certainly sees none of a point's candidates: both ends of
    its vertical lie in front of the camera (SKIP_MIN_DEPTH_M) and beyond one image border by
    SKIP_MARGIN_PX, so every candidate between does too (a segment in front of a pinhole
    projects to a segment)."""
    ends = _camera_points(xy, tilt, mount, candidates[[0, -1]])  # (P, 2, 3)
    rows, cols = snaps.depth.shape[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = project(ends, snaps.intrinsics[s])
    m = SKIP_MARGIN_PX
    same_side = (
        ((u < -m).all(-1))
        | ((v < -m).all(-1))
        | ((u > cols - 1 + m).all(-1))
        | ((v > rows - 1 + m).all(-1))
    )
    in_front = (ends[..., 2] > SKIP_MIN_DEPTH_M).all(-1)
    return ~(in_front & same_side)


def snapshot_crossings(
    xy: np.ndarray,
    tilt: np.ndarray,
    snaps: Snapshots,
    s: int,
    mount: CameraMount,
    candidates: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The first crossing from above (P, 3) in the camera frame (m) of the (P, 2) level-frame
    points `xy` in snapshot `s`, and whether there is one (P,) (eqs. 12-13)."""
    rows, cols = snaps.depth.shape[1:]
    k = len(candidates)
    cam = _camera_points(xy, tilt, mount, candidates)  # eq. 12, (P, K, 3)
    z_c = cam[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):  # z_c <= 0 is masked below
        u, v = project(cam, snaps.intrinsics[s])
    counts, ok = sample_bilinear(snaps.depth[s].reshape(-1), cols, rows, 0, u, v)
    ok &= z_c > 0
    measured = counts * snaps.scale_m[s]
    residual = measured - z_c
    hidden = ok & (residual < 0)
    j = k - 1 - np.argmax(hidden[..., ::-1], axis=-1)  # highest hidden candidate, (P,)
    row = np.arange(j.size) * k  # flat indices of candidates j and j + 1
    lo, hi = row + j, row + np.minimum(j + 1, k - 1)
    r, z_m = residual.reshape(-1), measured.reshape(-1)
    found = hidden.any(axis=-1) & (j < k - 1) & ok.reshape(-1)[hi]
    step = candidates[np.minimum(j + 1, k - 1)] - candidates[j]
    found &= ~shadow_edge(r[hi] - r[lo], z_m[lo], candidates[j], step, mount.origin[2])
    flat, fy = snaps.depth[s].reshape(-1), snaps.intrinsics[s][1]
    for c in (lo, hi):  # either candidate bracketing the crossing
        spread = bilinear_spread(flat, cols, rows, 0, u.reshape(-1)[c], v.reshape(-1)[c])
        found &= ~mixed_pixel(spread * snaps.scale_m[s], z_m[c], candidates[j], mount.origin[2], fy)
    t = np.divide(r[lo], r[lo] - r[hi], out=np.zeros(j.shape), where=found)  # r_j < 0 <= r_j+1
    x_c, y_c = cam[..., 0].reshape(-1), cam[..., 1].reshape(-1)
    crossing = np.stack(  # measured = predicted z_c there
        [_lerp(x_c[lo], x_c[hi], t), _lerp(y_c[lo], y_c[hi], t), _lerp(z_m[lo], z_m[hi], t)],
        axis=-1,
    )
    return crossing, found


def _lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    return a + t * (b - a)
