"""Height rules of paper sec. 3.1.3: the heights of one swing, and the body height.

Heights here are in the plan frame's z, of the foot tip: the point that touches the terrain
(shared.geometry's FK point; the sim's foot sphere sits just inside it).

Plan frame (decision). The planner plans the feet in one frame and the legs service tilts the
body against it by the tilt command T, as per-foot height offsets (services.legs `tilt_feet`:
body z = plan z + x sin T_pitch - y sin T_roll, x and y kept). With the body level, which is
what the tilt controller works for, the plan frame is the level frame less those offsets.
Terrain heights come from the camera in the world, so they are turned into the plan frame
with the tilt command of the request (`foot_height_from_terrain`): the planner's heights and
the tilt controller never level the same slope twice. The IMU's momentary attitude is left
out on purpose: it is the rocking the tilt controller is correcting, and taken in it carried
that rocking into the foot heights (rubble, seed 1: body roll/pitch max 6.0/10.9 deg with it,
2.5/3.2 without).

      in the world: body level, T_roll = -8 deg        in the plan frame
                          .-* uphill foot              [=====o=====]
             [=====o=====]                             *           *
         *.-'                                          the feet flat, as planned
     .-'  downhill foot   8 deg slope

  On an 8 deg side slope the robot starts with its feet flat in the plan frame and the tilt
  holds T_roll = -8 deg. The camera's world heights of the next footholds read flat again in
  the plan frame, so the planner does not level the slope a second time on top of T.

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
target does not flip between the two tripods every step), and (decision) at least `apex_room`
above the highest of them: room for that foot's next swing apex under the leg's reach
(`reach`). On flat ground the mean rule holds; on a 10 deg ramp the front feet stand ~40 mm
above the mean, and at 100 mm over the mean their swings would run out of reach (the legs
clamp, the feet come down off their footholds and the body rocks by 3-4 deg): the body rises
by what it takes. A new target is reached with the minimum-jerk `smooth_step`, a rise by
mid-step (RISE_BY_S, while the swing feet climb to their apexes), a descent over the rest of
the step: the body never jumps. Measured in pybullet, ramp scenario, tilt on: body
roll/pitch max 3.0/5.0 deg with the mean rule alone, 0.7/0.7 deg with both rules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.planner.plane import to_body
from services.planner.swing import smooth_step
from shared.config import Gait

RISE_BY_S = 0.5  # step progress by which a rising body reaches its new height


@dataclass(frozen=True)
class StepHeights:
    """The z values of one swing (planner world frame, foot tip)."""

    lift_z: float  # where the foot stands at lift-off: its last support height
    start_z: float  # eq. 2's start height after the rules
    apex_z: float  # eq. 3's mid height
    end_z: float  # eq. 4's end height: where the foot lands
    known: bool  # false: the terrain height at the foothold was unknown or rejected


def plan_z_row(tilt: tuple[float, float]) -> np.ndarray:
    """(3,) w with plan z = w . (offset from the body origin in the level frame that turns
    with the body's yaw), for the tilt command (roll, pitch) T of the legs (module docstring):
    plan z = z - (x sin T_pitch - y sin T_roll), so w = (-sin T_pitch, sin T_roll, 1)."""
    return np.array([-math.sin(tilt[1]), math.sin(tilt[0]), 1.0])


def foot_height_from_terrain(
    terrain_z: float,
    foothold_xy: np.ndarray,
    body_pose: np.ndarray,
    body_z: float,
    plan_z: np.ndarray,
) -> float:
    """Plan-frame height of a foot tip standing on terrain at world (estimate frame) height
    `terrain_z` under `foothold_xy`: its offset from the body origin of the pose estimate
    (x, y, z, yaw) in the level frame, into the plan frame (`plan_z_row`), then added to the
    planner's body height (the frames differ by the LPS correction of z)."""
    offset = np.append(to_body(body_pose[[0, 1, 3]], foothold_xy), terrain_z - body_pose[2])
    return body_z + float(plan_z @ offset)


def step_heights(lift_z: float, end_z: float | None, gait: Gait) -> StepHeights:
    """Apply the sec. 3.1.3 rules (module docstring) to one swing; `end_z` None = unknown."""
    known = end_z is not None and end_z - lift_z <= gait.max_step_up_m
    end = end_z if known else lift_z
    start = max(lift_z, end)
    return StepHeights(lift_z, start, start + gait.step_height_m, end, known)


def body_height_target(support_z: np.ndarray, gait: Gait, apex_room: float) -> float:
    """Body height body_height_m above the mean support height of the feet, and at least
    `apex_room` (m) above the highest (module docstring)."""
    return max(float(np.mean(support_z)) + gait.body_height_m, float(np.max(support_z)) + apex_room)


@dataclass(frozen=True)
class BodyHeight:
    """The body height over the step progress s: from z_from at s_from to z_to at s_to.
    A rise is done by mid-step (RISE_BY_S: before the swing feet reach their apexes, the
    moment the legs need the room), a descent over the whole step (after the feet are down,
    like the step-down rule)."""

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
