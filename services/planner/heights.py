"""Height rules of paper sec. 3.1.3: the heights of one swing, and the body height.

All heights are of the foot tip, in the plan frame's z: the frame the legs tilt the body
against (plan z = w . offset, w from the tilt command). Rules, plan frame and diagrams:
README.md, "Height rules"; decisions: docs/decisions.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.planner.plane import to_body
from services.planner.swing import smooth_step
from shared.config import Gait
from shared.messages import BLIND, FLAT, MEASURED

RISE_BY_S = 0.5  # step progress (1) by which a rising body reaches its new height


@dataclass(frozen=True)
class StepHeights:
    """The z values (m, plan frame, foot tip) of one swing, after the sec. 3.1.3 rules."""

    lift_z: float  # where the foot stands at lift-off: its last support height
    start_z: float  # eq. 2's start height after the rules
    apex_z: float  # eq. 3's mid height
    end_z: float  # eq. 4's end height: where the foot lands
    known: bool  # false: the terrain height at the foothold was unknown or rejected
    over_z: float  # where the travel ends over the touchdown before it drops onto end_z
    short: int = 0  # points along the path it could not clear (`clearance.clear_swing`)


def plan_z_row(tilt: tuple[float, float]) -> np.ndarray:
    """(3,) w = (-sin T_pitch, sin T_roll, 1) for the legs' tilt command T = (roll, pitch)
    (rad): plan z = w . (x, y, z), the offset (m) from the body origin in the level frame that
    turns with the body's yaw (the inverse of `services.legs.core.tilt_feet`)."""
    return np.array([-math.sin(tilt[1]), math.sin(tilt[0]), 1.0])


def foot_height_from_terrain(
    terrain_z: float,
    foothold_xy: np.ndarray,
    body_pose: np.ndarray,
    body_z: float,
    plan_z: np.ndarray,
) -> float:
    """Plan-frame height (m) of a foot tip on terrain at world (estimate frame) height
    `terrain_z` (m) under world `foothold_xy` (m): its level-frame offset from the pose
    estimate `body_pose` (x, y, z m, yaw rad), mapped by `plan_z` (`plan_z_row`), plus the
    planner's `body_z` (m; the frames differ by the LPS correction of z)."""
    offset = np.append(to_body(body_pose[[0, 1, 3]], foothold_xy), terrain_z - body_pose[2])
    return body_z + float(plan_z @ offset)


def step_heights(
    lift_z: float, end_z: float | None, gait: Gait, lower_z: float | None = None
) -> StepHeights:
    """The sec. 3.1.3 rules for one swing from `lift_z` (m) onto terrain `end_z` (m, None =
    unknown): an unknown end or a rise above max_step_up_m keeps lift_z, or lands on
    `lower_z` (m) where given (a blind foothold beyond a drop, `edges.shadow_floor`);
    start_z = max(lift_z, end_z); apex_z = start_z + step_height_m; the travel ends at
    over_z = start_z (a step down drops last)."""
    known = end_z is not None and end_z - lift_z <= gait.max_step_up_m
    unknown_z = lift_z if lower_z is None else lower_z
    end = end_z if known and end_z is not None else unknown_z
    start = max(lift_z, end)
    return StepHeights(lift_z, start, start + gait.step_height_m, end, known, start)


def declared_flat(world_xy: np.ndarray, start_xy: np.ndarray, radius_m: float) -> np.ndarray:
    """(k,) True for the footholds `world_xy` (k, 2) m within `radius_m` (m,
    gait.flat_start_radius_m) of the start position `start_xy` (m): ground the operator
    declared flat, never seen by the camera (the robot stood on it)."""
    return np.hypot(*(np.asarray(world_xy) - start_xy).T) <= radius_m


def footing(h: StepHeights, flat: bool) -> int:
    """The FOOTINGS code of a swing's landing: MEASURED on a terrain height known and accepted
    (`h.known`), else FLAT on declared-flat ground (`flat`), else BLIND."""
    if h.known:
        return MEASURED
    return FLAT if flat else BLIND


def body_height_target(support_z: np.ndarray, gait: Gait, apex_room: float) -> float:
    """Body height (m): body_height_m above the mean of the six support heights `support_z`
    (m), and at least `apex_room` (m, `reach.ReachCeiling.apex_room`) above the highest."""
    return max(float(np.mean(support_z)) + gait.body_height_m, float(np.max(support_z)) + apex_room)


@dataclass(frozen=True)
class BodyHeight:
    """The body height (m) over the step progress s: from z_from at s_from to z_to at s_to
    along g(u). A rise ends by RISE_BY_S (before the swing apexes), a descent at s = 1."""

    z_from: float
    z_to: float
    s_from: float = 0.0
    s_to: float = 1.0

    @classmethod
    def toward(cls, z_from: float, z_to: float, s_from: float) -> BodyHeight:
        rising = z_to > z_from and s_from < RISE_BY_S
        return cls(z_from, z_to, s_from, RISE_BY_S if rising else 1.0)

    def at(self, s: float) -> float:
        u = (s - self.s_from) / (self.s_to - self.s_from) if self.s_from < self.s_to else 1.0
        return self.z_from + (self.z_to - self.z_from) * smooth_step(u)

    def retargeted(self, s: float, z_to: float) -> BodyHeight:
        """Head for `z_to` from where the body is at s (position continuous)."""
        return BodyHeight.toward(self.at(s), z_to, s)

    def replanned(self, z_to: float) -> BodyHeight:
        """The same transition with a new end (only before any of it was published)."""
        return BodyHeight.toward(self.z_from, z_to, self.s_from)

    def settled(self) -> BodyHeight:
        """At rest at the end height (at every s), ready for the next step."""
        return BodyHeight(self.z_to, self.z_to)
