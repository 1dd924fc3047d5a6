"""Height rules of paper sec. 3.1.3: the heights of one swing, and the body height.

Heights here are in the planner's world z (the frame of the legged odometry, see `planner`),
of the foot tip: the point that touches the terrain (shared.geometry's FK point; the sim's
foot sphere sits just inside it), so a planted foot's z is the terrain height under it.

Per swing, from the leg's last support height (lift_z) and the terrain at its foothold:

    end_z  (eq. 4, touchdown)  terrain height at the foothold; unknown (no reply, invalid, or a
                               rise above gait.max_step_up_m, which is rejected) -> lift_z:
                               keep the last support height of that leg.
    start_z (eq. 2)            step up (end_z > lift_z): raised to end_z at once, the foot
                               rises straight up before it travels, so it does not hit the
                               obstacle's side; step down: kept at lift_z until the step ends.
    apex_z (eq. 3, -H + S_h)   S_h above the higher end: S_h raised by the observed rise.

      step up: start = end at once           step down: start kept to the end
              .--apex--.                        .--apex--.
             /          '.                     /          '.
      start +             * end           lift *             '.
            |      _______|___             ____|___            '.
      lift  *_____|                                |_____________* end
              rise first, then travel                  (then lift_z := end_z)

Decision: only rises are bounded by max_step_up_m (the key's name); a drop is accepted, the
legs service clamps what it cannot reach.

Body height: the body stays gait.body_height_m above the mean support height of all six feet
(each foot's current support height, or for a swinging foot the one it will land on; so the
target does not flip between the two tripods every step). A new target is reached with the
minimum-jerk `smooth_step` over the rest of the step: the body never jumps.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from services.planner.swing import smooth_step
from shared.config import Gait


@dataclass(frozen=True)
class StepHeights:
    """The z values of one swing (planner world frame, foot tip)."""

    lift_z: float  # where the foot stands at lift-off: its last support height
    start_z: float  # eq. 2's start height after the rules
    apex_z: float  # eq. 3's mid height
    end_z: float  # eq. 4's end height: where the foot lands
    known: bool  # false: the terrain height at the foothold was unknown or rejected


def foot_height_from_terrain(terrain_z: float, pose_z: float, body_z: float) -> float:
    """Planner-frame height of a foot tip standing on terrain at world (estimate frame)
    height `terrain_z`: into the body frame with the pose estimate (terrain - pose z), then
    out with the planner's body height (the frames differ by the LPS correction of z)."""
    return terrain_z - pose_z + body_z


def step_heights(lift_z: float, end_z: float | None, gait: Gait) -> StepHeights:
    """Apply the sec. 3.1.3 rules (module docstring) to one swing; `end_z` None = unknown."""
    known = end_z is not None and end_z - lift_z <= gait.max_step_up_m
    end = end_z if known else lift_z
    start = max(lift_z, end)
    return StepHeights(lift_z, start, start + gait.step_height_m, end, known)


def body_height_target(support_z: np.ndarray, gait: Gait) -> float:
    """Body height that keeps body_height_m above the mean support height of the feet."""
    return float(np.mean(support_z)) + gait.body_height_m


@dataclass(frozen=True)
class BodyHeight:
    """The body height over the step progress s: from z_from at s_from to z_to at s = 1."""

    z_from: float
    z_to: float
    s_from: float = 0.0

    def at(self, s: float) -> float:
        u = (s - self.s_from) / (1.0 - self.s_from) if self.s_from < 1.0 else 1.0
        return self.z_from + (self.z_to - self.z_from) * smooth_step(u)

    def retargeted(self, s: float, z_to: float) -> BodyHeight:
        """Head for `z_to` from where the body is at s (position continuous)."""
        return BodyHeight(self.at(s), z_to, s)

    def replanned(self, z_to: float) -> BodyHeight:
        """The same transition with a new end (only before any of it was published)."""
        return replace(self, z_to=z_to)

    def settled(self) -> BodyHeight:
        """At rest at the end height (at every s), ready for the next step."""
        return BodyHeight(self.z_to, self.z_to, 0.0)
