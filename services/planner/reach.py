"""The ceiling of one leg's workspace (eq. 15 within the joint limits): how high a foot can
be lifted, which sets how high the body stands over its highest foot
(`heights.body_height_target`). Diagram: README.md, "Reach ceiling"; the decision:
docs/decisions.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.config import RobotConfig
from shared.geometry import hip_positions, joint_limits, leg_ik

REACH_MARGIN_M = 0.002  # m kept under the ceiling at a stride's middle (rounding)
STEP_M = 0.0005  # m, grid of the ceiling, horizontally and vertically


@dataclass(frozen=True)
class ReachCeiling:
    """The highest reachable foot tip z (m, relative to the hip) per horizontal distance r
    from the hip (m), sampled from eq. 15 within the femur and tibia limits."""

    r: np.ndarray  # (n,) m, horizontal distance from the hip, increasing
    z: np.ndarray  # (n,) m, the ceiling there; -inf where no foot position exists
    hips: np.ndarray  # (6, 2) m, hip x, y in the body frame

    @classmethod
    def of(cls, cfg: RobotConfig) -> ReachCeiling:
        leg = cfg.leg
        span = leg.coxa_m + leg.femur_m + leg.tibia_m
        r = np.arange(0.0, span, STEP_M)
        z = np.arange(-(leg.femur_m + leg.tibia_m), 0.0, STEP_M) + leg.coxa_drop_m
        grid = np.stack(np.broadcast_arrays(r[:, None], 0.0, z[None, :]), axis=-1)
        q, exact = leg_ik(cfg, grid)
        lo, hi = joint_limits(cfg)
        ok = exact & np.all((q[..., 1:] >= lo[1:3]) & (q[..., 1:] <= hi[1:3]), axis=-1)
        # per r: from the lowest reachable z, the last z before the first unreachable one
        first = np.argmax(ok, axis=1)
        above = np.arange(len(z))[None, :] >= first[:, None]
        blocked = above & ~ok
        top = np.where(blocked.any(axis=1), np.argmax(blocked, axis=1) - 1, len(z) - 1)
        ceiling = np.where(ok.any(axis=1), z[top], -np.inf)
        return cls(r, ceiling, hip_positions(cfg)[:, :2])

    def headroom(self, leg: int, feet_body: np.ndarray) -> np.ndarray:
        """(n,) m, how far under the ceiling leg `leg`'s (n, 3) body-frame foot points (m)
        are (negative: out of reach)."""
        r = np.hypot(*(feet_body[:, :2] - self.hips[leg - 1]).T)
        return np.interp(r, self.r, self.z, right=-np.inf) - feet_body[:, 2]

    def apex_room(self, neutral_body: np.ndarray, step_height: float) -> float:
        """Least body height (m) over a support foot that keeps a swing apex `step_height` (m)
        above it, at the (6, 3) body-frame `neutral_body` points (m), REACH_MARGIN_M under
        the ceiling."""
        r = np.hypot(*(neutral_body[:, :2] - self.hips).T)
        return step_height + REACH_MARGIN_M - float(np.min(np.interp(r, self.r, self.z)))
