r"""The height search (paper eqs. 11-14), vectorised: every foothold x every candidate height x
every snapshot in one numpy pass.

For a foothold at (X_B, Y_B) in a snapshot's body frame, the terrain height h is unknown, so
candidates h_k are swept along the vertical line above it. Each candidate is a body point
(X_B, Y_B, h_k) -> camera point (eq. 12) -> pixel (u, v) and predicted depth z_c; the image
gives the measured depth at (u, v). (A tilted body: (X_B, Y_B, h_k) is in the level frame and
turns into the body first, `frames.tilt_rotation`.) The residual r = measured - predicted
tells free space from hidden space:

      camera o .  .                   . : rays to candidates on the vertical line over a foothold
                .    .   .   . +      + : r >= 0, free space: the ray ends beyond the candidate
                    .     .    +      - : r <  0, hidden: a nearer surface ends the ray first
                        .    . +      x : the first crossing from above, where r turns from
                 +-------------x---+      >= 0 to < 0: the visible surface on that line
                 |      box    -   |
                 |             -   |
        ---------+-------------+---+--------- floor
                            foothold

The FIRST crossing from above is the answer: the highest candidate pair (k, k + 1), both
with valid depth, with r_k < 0 <= r_(k+1); linear interpolation of r between them gives the
crossing, and its camera point (x_c, y_c, measured z_c) goes back to the body (eq. 13 is the
z of that), into the level frame, and to the world by eq. 14 (Z_w = Z_B + z of the snapshot
body). Why the first from above: along the
line the camera proves every candidate above that point to be free space, nothing below it.
On open terrain that is the surface. For a foothold in an obstacle's shadow (hidden behind
its top edge as seen from the camera) it is where the grazing ray passes over the edge, an
upper bound of the hidden terrain, and there the measured depth jumps from the edge to the
floor behind it. Between two candidates dh apart, a level surface under a camera H above it
changes the residual by about (depth / H + 1) dh (its measured depth grows as the ray flattens;
~12 mm at 3 mm steps 0.4 m away, more at grazing views); a shadow's edge by the shadow's length
along the ray. Decision: a crossing whose residual jumps by more than SHADOW_FACTOR times
that is a shadow's edge, not a surface (`shadow_edge`), and that view does not know the height
there. Beside a box, where every view from the centre line is in its shadow, that is the
truth: the planner keeps the leg's support height; behind a step down a nearer view sees over
the edge. A shorter shadow (a jump under the bound: a few mm of obstacle) still reads its
grazing ray, at most ~4 candidate steps high: L sin(depression) with L < 2 (1 / sin + 1) dh.

      r (measured - predicted) along the candidates, from the top down:
        surface:  +9 +6 +3 | -1 -4 -7      shadow:  +60 +55 +52 | -24 -24 -23
                           ^ the usual step                     ^ the jump

Unknown (valid false, height 0), never a guess: the foothold out of view, a 0 (no return)
pixel at the crossing, a hole between the bracketing candidates, a shadow's edge, or no
crossing in the sweep (terrain out of the candidate range). Per foothold the NEWEST snapshot
with a crossing wins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.height.depth import sample_bilinear
from services.height.frames import (
    CameraMount,
    body_to_camera,
    camera_to_body,
    project,
    tilt_rotation,
    world_to_snapshot_body,
)
from services.height.ring import Snapshots

SHADOW_FACTOR = 2.0  # a crossing's residual jump beyond this many level-surface steps: a shadow


def shadow_edge(
    jump: np.ndarray, measured: np.ndarray, height: np.ndarray, dh: np.ndarray, camera_h: float
) -> np.ndarray:
    """Whether a crossing is a shadow's edge (module docstring): its residual `jump` between
    candidates `dh` apart, the first of them at body height `height` with `measured` depth,
    against a level surface seen from the camera at body height `camera_h`."""
    with np.errstate(divide="ignore"):  # at the camera's own height any jump is a surface
        level = (measured / np.maximum(camera_h - height, 0.0) + 1.0) * dh
    return jump > SHADOW_FACTOR * level


@dataclass(frozen=True)
class Sweep:
    """Candidate heights in the snapshot body frame: ground_m +- the range, every step_m."""

    ground_m: float  # body-frame height of the ground under the snapshot (-gait.body_height_m)
    below_m: float = 0.15
    above_m: float = 0.15
    step_m: float = 0.003

    def heights(self) -> np.ndarray:
        """(K,) candidate heights, ascending."""
        n = round((self.below_m + self.above_m) / self.step_m) + 1
        return np.linspace(self.ground_m - self.below_m, self.ground_m + self.above_m, n)


@dataclass(frozen=True)
class Heights:
    """Per foothold: world terrain height (0 where unknown), known or not, and the snapshot
    that gave it (sequence number -1 and stamp 0 where none)."""

    height: np.ndarray
    valid: np.ndarray
    seq: np.ndarray
    stamp: np.ndarray

    @classmethod
    def unknown(cls, n: int) -> Heights:
        return cls(np.zeros(n), np.zeros(n, bool), np.full(n, -1, np.int64), np.zeros(n))


def terrain_heights(
    world_xy: np.ndarray, snaps: Snapshots, mount: CameraMount, candidates: np.ndarray
) -> Heights:
    """World terrain heights at footholds world_xy (F, 2) from the snapshots (eqs. 11-14)."""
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
    """Level-frame terrain height (S, F) of each foothold in each snapshot (the body-frame
    Z_B of eq. 13 for a level body), and whether a crossing was found there (S, F)."""
    n_snap, rows, cols = snaps.depth.shape
    k = len(candidates)
    origin = mount.origin
    xy = world_to_snapshot_body(world_xy[None], snaps.pose[:, None])  # eq. 11, (S, F, 2)
    level = np.empty((*xy.shape[:2], k, 3))  # candidates on the vertical over each foothold
    level[..., :2] = xy[:, :, None]
    level[..., 2] = candidates
    tilt = tilt_rotation(snaps.attitude)  # (S, 3, 3)
    body = level @ tilt[:, None]  # P_B = R_t^T P_L, as rows
    cam = body_to_camera(body, mount)  # eq. 12, (S, F, K, 3)
    z_c = cam[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):  # z_c <= 0 is masked below
        u, v = project(cam, snaps.intrinsics[:, None, None])
    image = np.arange(n_snap)[:, None, None]
    counts, ok = sample_bilinear(snaps.depth.reshape(-1), cols, rows, image, u, v)
    ok &= z_c > 0
    measured = counts * snaps.scale_m[:, None, None]
    residual = measured - z_c
    hidden = ok & (residual < 0)
    j = k - 1 - np.argmax(hidden[..., ::-1], axis=-1)  # highest hidden candidate, (S, F)
    row = np.arange(j.size).reshape(j.shape) * k  # flat indices of candidates j and j + 1
    lo, hi = row + j, row + np.minimum(j + 1, k - 1)
    r, z_m = residual.reshape(-1), measured.reshape(-1)
    found = hidden.any(axis=-1) & (j < k - 1) & ok.reshape(-1)[hi]
    step = candidates[np.minimum(j + 1, k - 1)] - candidates[j]
    found &= ~shadow_edge(r[hi] - r[lo], z_m[lo], candidates[j], step, origin[2])
    t = np.divide(r[lo], r[lo] - r[hi], out=np.zeros(j.shape), where=found)  # r_j < 0 <= r_j+1
    x_c, y_c = cam[..., 0].reshape(-1), cam[..., 1].reshape(-1)
    crossing = np.stack(  # measured = predicted z_c there
        [_lerp(x_c[lo], x_c[hi], t), _lerp(y_c[lo], y_c[hi], t), _lerp(z_m[lo], z_m[hi], t)],
        axis=-1,
    )
    at = camera_to_body(crossing, mount)  # eq. 13 is its z
    return np.einsum("sj,sfj->sf", tilt[:, 2], at), found  # P_L = R_t P_B, its z


def _lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    return a + t * (b - a)
