"""Leg motion controller core (paper sec. 3.2, eq. 15): pure numpy, no I/O.

Per tick, with fresh foot targets (body frame, before tilt, from the planner):

1. tilt: the commanded roll and pitch are the body attitude the legs add relative to the plane
   of the feet, applied as per-foot height offsets (`tilt_feet`);
2. reach: a target outside the leg's reachable annulus is pulled onto it (`clamp_to_reach`);
3. inverse kinematics, eq. 15 (`shared.geometry.leg_ik`), then the joint limits (`solve_joints`);
4. time: the paper interpolates the planned path points in time; the planner already sends one
   target per tick, so what is left is to keep each joint within the servo speed
   (`rate_limit`), which also smooths jumps (a restarted planner, the end of a hold);
5. final guards: no non-finite value (`guard_finite`) and no angle outside the joint limits
   (`clip_to_limits`, counted) ever reaches a servo, whatever the steps before computed.

The inputs are bus data and defended here too: `dt` is clamped (`shared.timestep.clamp_dt`),
the tilt command to +-tilt.max_deg (`clamp_tilt`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from shared.config import RobotConfig
from shared.geometry import (
    body_to_leg,
    clamp_tilt,
    joint_limits,
    leg_ik,
    neutral_feet,
    wrap_angle,
)
from shared.timestep import clamp_dt

# Excesses this small are rounding (a straight leg, a joint exactly at its limit), not faults:
# they are clipped like the others but not flagged.
REACH_TOL_M = 1e-9
LIMIT_TOL_RAD = 1e-9


def tilt_feet(feet_body: np.ndarray, roll: float, pitch: float) -> np.ndarray:
    """Foot targets for a body tilted by (roll, pitch) relative to the plane of the feet, as
    per-foot height offsets (paper sec. 3.4: the leg motion controller applies the tilt
    commands as foot height offsets):

        dz_i = x_i sin(pitch) - y_i sin(roll)

    A positive roll lowers the left feet (y > 0) in the body frame: the left side rises.
    A positive pitch raises the front feet: the nose goes down (the ROS convention).

    Decision: offsets, not the rotation R^T p about the body origin. To first order they are
    the same tilt, but a rotation also moves the feet sideways by z sin(angle) (14 mm for
    8 deg at 100 mm body height), so a foot would land that far from the foothold the planner
    predicted on a slope the tilt holds level; with offsets the feet keep their planned x, y.
    """
    out = np.array(feet_body, dtype=float, copy=True)
    out[..., 2] += out[..., 0] * math.sin(pitch) - out[..., 1] * math.sin(roll)
    return out


def clamp_to_reach(cfg: RobotConfig, feet_leg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pull leg-frame targets onto the reachable annulus [|L2 - L3|, L2 + L3] around the femur
    axis (where eq. 15 has |C3| <= 1): the femur-axis-to-foot vector is scaled, the coxa angle
    kept, so the result is the nearest reachable point in the leg's plane.

    Returns the clamped (..., 3) targets and which were out of reach. A target exactly on the
    femur axis has no direction and is pushed straight down.
    """
    leg = cfg.leg
    x, y, z = feet_leg[..., 0], feet_leg[..., 1], feet_leg[..., 2]
    heading = np.arctan2(y, x)
    r = np.hypot(x, y) - leg.coxa_m
    dz = z - leg.coxa_drop_m
    dist = np.hypot(r, dz)
    lo, hi = abs(leg.femur_m - leg.tibia_m), leg.femur_m + leg.tibia_m
    unreachable = (dist < lo - REACH_TOL_M) | (dist > hi + REACH_TOL_M)
    has_dir = dist > 0.0
    safe = np.where(has_dir, dist, 1.0)
    unit_r = np.where(has_dir, r / safe, 0.0)
    unit_z = np.where(has_dir, dz / safe, -1.0)
    d = np.clip(dist, lo, hi)
    horiz = leg.coxa_m + unit_r * d
    clamped = np.stack(
        [horiz * np.cos(heading), horiz * np.sin(heading), leg.coxa_drop_m + unit_z * d], -1
    )
    return np.where(unreachable[..., None], clamped, feet_leg), unreachable


def solve_joints(
    cfg: RobotConfig, feet_body: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body-frame foot targets (6, 3) -> (18,) joint angles via eq. 15, with out-of-reach
    targets clamped (`clamp_to_reach`) and the angles clipped to the joint limits.

    Returns (joints, unreachable (6,), limited (18,)).
    """
    clamped, unreachable = clamp_to_reach(cfg, body_to_leg(cfg, feet_body))
    q, _ = leg_ik(cfg, clamped)
    q = wrap_angle(q.reshape(-1))  # limits are stated on (-pi, pi]
    lo, hi = joint_limits(cfg)
    limited = (q < lo - LIMIT_TOL_RAD) | (q > hi + LIMIT_TOL_RAD)
    return np.clip(q, lo, hi), unreachable, limited


def rate_limit(
    previous: np.ndarray, target: np.ndarray, max_step: float
) -> tuple[np.ndarray, np.ndarray]:
    """Move each joint from `previous` towards `target` by at most `max_step` (rad): the servo
    speed over one tick (sec. 3.2, interpolation in time). A negative `max_step` is none.
    Returns (joints, limited)."""
    max_step = max(max_step, 0.0)
    step = target - previous
    limited = np.abs(step) > max_step
    return previous + np.clip(step, -max_step, max_step), limited


def guard_finite(joints: np.ndarray, last_good: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Replace any non-finite joint by the last good command (eq. 15 note: never send a NaN).
    Returns (joints, replaced)."""
    bad = ~np.isfinite(joints)
    return np.where(bad, last_good, joints), bad


def clip_to_limits(cfg: RobotConfig, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The command within the joint limits, whatever computed it. Returns (joints, clipped)."""
    lo, hi = joint_limits(cfg)
    clipped = (joints < lo - LIMIT_TOL_RAD) | (joints > hi + LIMIT_TOL_RAD)
    return np.clip(joints, lo, hi), clipped


class LegState(Enum):
    """What the leg controller does this tick."""

    WAITING = "waiting"  # no foot targets ever: stand in the neutral stance
    TRACKING = "tracking"  # fresh targets: tilt, clamp, IK, limits, rate limit
    HOLDING = "holding"  # targets stale after tracking (planner late or gone): hold the stance


@dataclass(frozen=True)
class LegOutput:
    joints: np.ndarray  # (18,) rad, finite and within the limits
    state: LegState
    unreachable: np.ndarray  # (6,) legs whose target was clamped onto the reachable annulus
    limited: np.ndarray  # (18,) joints clipped to their limits
    rate_limited: np.ndarray  # (18,) joints slowed to the servo speed
    nonfinite: np.ndarray  # (18,) joints replaced by the last good command
    clipped: np.ndarray  # (18,) joints of the final command clipped to their limits
    tilt_clamped: bool  # the tilt command exceeded tilt.max_deg


class LegController:
    """Foot targets and tilt in, one joint command per tick out (sec. 3.2)."""

    def __init__(self, cfg: RobotConfig) -> None:
        self._cfg = cfg
        self._max_speed = math.radians(cfg.servo.max_speed_dps)
        self.neutral, _, _ = solve_joints(cfg, neutral_feet(cfg))
        self._last = self.neutral.copy()
        self._tracked = False

    def update(
        self, dt: float, feet: np.ndarray | None, tilt: tuple[float, float] | None
    ) -> LegOutput:
        """One tick of `dt` s. `feet` (6, 3) body frame, None if stale or missing; `tilt`
        (roll, pitch) rad, None if stale (then no tilt)."""
        none6, none18 = np.zeros(6, bool), np.zeros(18, bool)
        if feet is None:
            # Before any targets, _last is the neutral stance; after, the last command.
            state = LegState.HOLDING if self._tracked else LegState.WAITING
            return LegOutput(self._last.copy(), state, none6, none18, none18, none18, none18, False)
        roll, pitch, tilt_clamped = clamp_tilt(self._cfg, *(tilt or (0.0, 0.0)))
        target, unreachable, limited = solve_joints(self._cfg, tilt_feet(feet, roll, pitch))
        q, slowed = rate_limit(self._last, target, self._max_speed * clamp_dt(self._cfg, dt))
        q, replaced = guard_finite(q, self._last)
        q, clipped = clip_to_limits(self._cfg, q)
        self._last = q
        self._tracked = True
        return LegOutput(
            q.copy(),
            LegState.TRACKING,
            unreachable,
            limited,
            slowed,
            replaced,
            clipped,
            tilt_clamped,
        )
