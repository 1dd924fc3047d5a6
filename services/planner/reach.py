"""How high a foot can be lifted: the ceiling of one leg's workspace, which sets how high the
body must stand over its highest foot (`heights.body_height_target`).

Decision (not in the paper). With the body level on a slope the feet stand at very different
heights in the body: on a 10 deg ramp the front feet are ~40 mm above the mean support
height, and at 100 mm over the mean their swing apexes (S_h above the support) run into the
hole around the femur axis: the tibia folds to -150 deg at most and the femur lifts to
+90 deg. The legs service clamps, the foot comes down off its path and off its foothold (by
up to 9 cm, measured in pybullet) and the body rocks by 3-4 deg. So the body keeps at least
`apex_room` over the highest support foot: room for an apex S_h above it, at the middle of a
stride, REACH_MARGIN_M under the ceiling.

      z (leg frame)            side view of one leg (module shared.geometry): the femur axis
        ^                      o, and around it the hole the foot cannot enter: the tibia
        |  o femur axis        folds to -150 deg at most (and the femur lifts to +90 deg), so
        | ( hole )             a foot raised at a horizontal distance r meets the hole's
        |  '-.__.-' ceiling    lower edge: the ceiling. Swing paths run below the femur axis;
        |   reachable          the ceiling is where eq. 15's solution first leaves the limits
        +-----------------> r  when the foot is raised from the bottom of the workspace.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.config import RobotConfig
from shared.geometry import hip_positions, joint_limits, leg_ik

REACH_MARGIN_M = 0.002  # kept under the ceiling (rounding; flat walking keeps 3.6 mm)
STEP_M = 0.0005  # grid of the ceiling, horizontally and vertically


@dataclass(frozen=True)
class ReachCeiling:
    """The highest reachable foot tip z (m, relative to the hip) per horizontal distance."""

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
        """(n,) m, how far under the ceiling leg `leg`'s (n, 3) body-frame foot points are
        (negative: out of reach)."""
        r = np.hypot(*(feet_body[:, :2] - self.hips[leg - 1]).T)
        return np.interp(r, self.r, self.z, right=-np.inf) - feet_body[:, 2]

    def apex_room(self, neutral_body: np.ndarray, step_height: float) -> float:
        """Least body height (m) over a foot's support for a swing apex `step_height` above it
        at the (6, 3) neutral points, the middle of a stride, to stay under the ceiling."""
        r = np.hypot(*(neutral_body[:, :2] - self.hips).T)
        return step_height + REACH_MARGIN_M - float(np.min(np.interp(r, self.r, self.z)))
