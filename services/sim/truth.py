"""Ground truth from per-tick contact data, pure: touchdowns and swing collisions.

Per control tick the world reports the robot's contact points with the terrain (link, normal,
normal force, position). `classify_contacts` reduces them to per-leg facts and
`ContactTracker` turns the sequence of those into events:

- a foot is *airborne* once it has had no terrain contact for `lift_ticks` consecutive ticks
  and its tip has risen `LIFT_CLEARANCE_M` above the terrain (so stance chatter of compliant
  servos, the foot a fraction of a millimetre off the ground, is not a step);
- a *touchdown* is the first supporting foot contact (normal within ~45 deg of vertical,
  n_z >= `SUPPORT_NORMAL_Z`) of an airborne foot;
- a *collision* is a coxa, femur or tibia contact with the terrain (at any time), or a foot
  contact with a mostly horizontal normal while the foot is airborne (stubbing a step's side).
  At most one per leg per step: the flag re-arms when the foot lifts off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.geometry import N_LEGS

LIFT_CLEARANCE_M = 0.003  # a foot this high above the terrain has really lifted off
SUPPORT_NORMAL_Z = 0.7  # cos(~45 deg): steeper contact normals do not carry the foot
LINK_PARTS = ("coxa", "femur", "tibia", "foot")


@dataclass(frozen=True)
class Contacts:
    """Robot-terrain contact points of one tick, as arrays of n points."""

    leg: np.ndarray  # (n,) leg 1..6, 0 = the body
    part: np.ndarray  # (n,) index into LINK_PARTS (ignored for the body)
    normal_z: np.ndarray  # (n,) z of the contact normal, pointing from the terrain to the robot
    force: np.ndarray  # (n,) N, normal force
    position: np.ndarray  # (n, 3) m, world contact point on the robot


@dataclass(frozen=True)
class LegContacts:
    """Per-leg facts of one tick."""

    foot: np.ndarray  # (6,) bool, any foot contact
    support: np.ndarray  # (6,) bool, a supporting foot contact
    side: np.ndarray  # (6,) bool, a mostly horizontal foot contact
    side_point: np.ndarray  # (6, 3) where (the last such point)
    force: np.ndarray  # (6,) N, summed foot normal force
    link: list[str]  # (6,) coxa / femur / tibia touching the terrain, "" for none
    link_point: np.ndarray  # (6, 3) where
    body: bool  # the body box touches the terrain


def classify_contacts(c: Contacts) -> LegContacts:
    """Reduce one tick's contact points to per-leg facts."""
    out = LegContacts(
        foot=np.zeros(N_LEGS, bool),
        support=np.zeros(N_LEGS, bool),
        side=np.zeros(N_LEGS, bool),
        side_point=np.zeros((N_LEGS, 3)),
        force=np.zeros(N_LEGS),
        link=[""] * N_LEGS,
        link_point=np.zeros((N_LEGS, 3)),
        body=bool(np.any(c.leg == 0)),
    )
    foot_part = LINK_PARTS.index("foot")
    for leg, part, nz, f, pos in zip(c.leg, c.part, c.normal_z, c.force, c.position, strict=True):
        if leg == 0:
            continue
        i = int(leg) - 1
        if part != foot_part:
            out.link[i] = LINK_PARTS[part]
            out.link_point[i] = pos
            continue
        out.foot[i] = True
        out.force[i] += f
        if nz >= SUPPORT_NORMAL_Z:
            out.support[i] = True
        else:
            out.side[i] = True
            out.side_point[i] = pos
    return out


@dataclass(frozen=True)
class Collision:
    leg: int  # 1..6
    link: str
    position: np.ndarray  # (3,) m, world


class ContactTracker:
    """Touchdown and collision events from the per-tick `LegContacts` sequence (see the module
    docstring). All feet start on the ground."""

    def __init__(self, lift_ticks: int = 2) -> None:
        self.lift_ticks = lift_ticks
        self.airborne = np.zeros(N_LEGS, bool)
        self.ticks_free = np.zeros(N_LEGS, int)
        self.collided = np.zeros(N_LEGS, bool)

    def update(
        self, lc: LegContacts, clearance: np.ndarray | None = None
    ) -> tuple[list[int], list[Collision]]:
        """One tick: (legs 1..6 that touched down, collisions). `clearance`: (6,) m, each foot
        tip's height above the terrain under it (None: not checked)."""
        self.ticks_free = np.where(lc.foot, 0, self.ticks_free + 1)
        lifted = ~self.airborne & (self.ticks_free >= self.lift_ticks)
        if clearance is not None:
            lifted &= clearance > LIFT_CLEARANCE_M
        self.collided &= ~lifted  # a new step re-arms the collision report
        self.airborne |= lifted
        collisions = []
        for i in range(N_LEGS):
            if self.collided[i]:
                continue
            if lc.link[i]:
                collisions.append(Collision(i + 1, lc.link[i], lc.link_point[i].copy()))
            elif self.airborne[i] and lc.side[i]:
                collisions.append(Collision(i + 1, "foot", lc.side_point[i].copy()))
            else:
                continue
            self.collided[i] = True
        down = self.airborne & lc.support
        self.airborne &= ~down
        return [int(i) + 1 for i in np.flatnonzero(down)], collisions
