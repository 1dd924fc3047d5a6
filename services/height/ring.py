"""The snapshot ring (paper sec. 3.1.3: the last six depth snapshots with body pose and
attitude, newest last, shifted left) and the pose history that tags each snapshot with the
pose at its image's stamp. README.md, "The snapshot ring".
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from shared.geometry import wrap_angle

RING_SIZE = 6  # snapshots (paper): where the rear legs land three gait cycles later
LEVEL = (0.0, 0.0)  # rad, roll and pitch of a level body
_STAMP_EPS = 1e-9  # s; bus stamps are tick * period: 1.1 - 1.0 must count as 0.1
SAME_VIEW_M = 0.01  # m, and
SAME_VIEW_RAD = np.radians(1.0)  # rad: a snapshot this near the newest one's pose sees the same
#   ground; it is not kept, so a robot standing still (a held step tried again) keeps the older
#   views of the ground under it. Walking moves the body S_s / 2 (50 mm) between touchdowns.


@dataclass(frozen=True)
class Snapshots:
    """The filled part of the ring, oldest first, newest last (views into the ring)."""

    depth: np.ndarray  # (S, H, W) uint16 counts, 0 = no return
    scale_m: np.ndarray  # (S,) metres per count
    intrinsics: np.ndarray  # (S, 4) fx, fy, cx, cy (px)
    pose: np.ndarray  # (S, 4) world body pose x, y, z (m), yaw (rad) at the image's stamp
    attitude: np.ndarray  # (S, 2) body roll, pitch (rad) at the image's stamp
    stamp: np.ndarray  # (S,) image stamps (s)
    seq: np.ndarray  # (S,) sequence numbers, increasing with every snapshot taken

    def __len__(self) -> int:
        return len(self.seq)


class SnapshotRing:
    """Fixed buffers for `size` snapshots with the paper's shift-left semantics, preallocated
    so a query reads one contiguous (S, H, W) block. An image of a new size clears the ring."""

    def __init__(self, size: int = RING_SIZE) -> None:
        self.size = size
        self._depth = np.zeros((size, 0, 0), np.uint16)
        self._scale = np.zeros(size)
        self._intr = np.zeros((size, 4))
        self._pose = np.zeros((size, 4))
        self._attitude = np.zeros((size, 2))
        self._stamp = np.zeros(size)
        self._seq = np.full(size, -1, np.int64)
        self._count = 0
        self._next_seq = 0

    def __len__(self) -> int:
        return self._count

    def clear(self) -> None:
        self._count = 0

    def push(
        self,
        depth: np.ndarray,
        scale_m: float,
        intrinsics: np.ndarray,
        pose: np.ndarray,
        stamp: float,
        attitude: tuple[float, float] | np.ndarray = LEVEL,
    ) -> int:
        """Store a snapshot as the newest: `depth` (H, W) uint16 counts of `scale_m` (m),
        `intrinsics` (fx, fy, cx, cy) px, world body `pose` (x, y, z m, yaw rad), image `stamp`
        (s), body `attitude` (roll, pitch) rad. Returns its sequence number."""
        if depth.shape != self._depth.shape[1:]:
            self._depth = np.zeros((self.size, *depth.shape), np.uint16)
            self._count = 0
        seq = self._next_seq
        self._next_seq += 1
        for buf, value in (
            (self._depth, depth),
            (self._scale, scale_m),
            (self._intr, intrinsics),
            (self._pose, pose),
            (self._attitude, attitude),
            (self._stamp, stamp),
            (self._seq, seq),
        ):
            buf[:-1] = buf[1:]  # shift left: the oldest drops out
            buf[-1] = value
        self._count = min(self._count + 1, self.size)
        return seq

    def view(self) -> Snapshots:
        k = self.size - self._count
        return Snapshots(
            self._depth[k:],
            self._scale[k:],
            self._intr[k:],
            self._pose[k:],
            self._attitude[k:],
            self._stamp[k:],
            self._seq[k:],
        )


def same_view(a: np.ndarray, b: np.ndarray) -> bool:
    """Two world body poses (x, y, z m, yaw rad) within SAME_VIEW_M and SAME_VIEW_RAD."""
    moved = float(np.linalg.norm(b[:3] - a[:3]))
    return moved < SAME_VIEW_M and abs(float(wrap_angle(b[3] - a[3]))) < SAME_VIEW_RAD


class PoseHistory:
    """Recent (stamp s, pose) pairs: the planner's world body pose estimate (x, y, z m, yaw
    rad), or the IMU's body attitude (roll, pitch rad); the `angles` components interpolate
    the short way round. Entries may come slightly out of order; a stamp more than `reset_s`
    (s) before the newest means a new run and clears the history; at most `maxlen` are kept."""

    def __init__(
        self, maxlen: int = 256, reset_s: float = 1.0, angles: tuple[int, ...] = (3,)
    ) -> None:
        self.maxlen = maxlen
        self.reset_s = reset_s
        self.angles = list(angles)
        self._stamps: list[float] = []
        self._poses: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self._stamps)

    def add(self, stamp: float, pose: np.ndarray) -> None:
        if self._stamps and stamp < self._stamps[-1] - self.reset_s:
            self._stamps.clear()
            self._poses.clear()
        i = bisect.bisect_left(self._stamps, stamp)
        pose = np.asarray(pose, dtype=float)
        if i < len(self._stamps) and self._stamps[i] == stamp:
            self._poses[i] = pose
            return
        self._stamps.insert(i, stamp)
        self._poses.insert(i, pose)
        if len(self._stamps) > self.maxlen:
            del self._stamps[0], self._poses[0]

    def at(self, t: float, tolerance_s: float) -> np.ndarray | None:
        """Pose at time `t` (s): linear between the entries around t (angles the short way
        round); outside the history the nearest entry if within `tolerance_s` (s), else None."""
        stamps = self._stamps
        i = bisect.bisect_left(stamps, t)
        if i == len(stamps) or (i == 0 and stamps[0] != t):
            j = min(i, len(stamps) - 1)
            near = j >= 0 and abs(stamps[j] - t) <= tolerance_s + _STAMP_EPS
            return self._poses[j].copy() if near else None
        if stamps[i] == t:
            return self._poses[i].copy()
        a, b = self._poses[i - 1], self._poses[i]
        w = (t - stamps[i - 1]) / (stamps[i] - stamps[i - 1])
        step = b - a
        step[self.angles] = wrap_angle(step[self.angles])
        return a + w * step
