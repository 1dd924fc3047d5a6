"""Touchdown and swing-collision detection on synthetic contact sequences."""

from __future__ import annotations

import numpy as np

from services.sim.truth import (
    LINK_PARTS,
    Contacts,
    ContactTracker,
    LegContacts,
    classify_contacts,
)

UP, SIDE = 1.0, 0.1  # contact normal z: supporting, and mostly horizontal


def contacts(*points: tuple[int, str, float, float]) -> Contacts:
    """Contact points (leg 0..6 with 0 the body, part, normal z, force)."""
    n = len(points)
    return Contacts(
        leg=np.array([q[0] for q in points], int),
        part=np.array([LINK_PARTS.index(q[1]) for q in points], int),
        normal_z=np.array([q[2] for q in points], float),
        force=np.array([q[3] for q in points], float),
        position=np.arange(3 * n, dtype=float).reshape(n, 3),
    )


def stance(*lifted: int, extra: tuple = ()) -> LegContacts:
    """All feet down but the `lifted` legs, plus `extra` contact points."""
    feet = [(leg, "foot", UP, 4.0) for leg in range(1, 7) if leg not in lifted]
    return classify_contacts(contacts(*feet, *extra))


def run(tracker: ContactTracker, frames: list[LegContacts]) -> list[tuple[list, list]]:
    return [tracker.update(f) for f in frames]


def test_classify_sums_forces_and_splits_support_from_side_contacts() -> None:
    lc = classify_contacts(
        contacts(
            (1, "foot", UP, 3.0),
            (1, "foot", 0.8, 2.0),
            (2, "foot", SIDE, 1.0),
            (3, "tibia", UP, 5.0),
            (0, "coxa", UP, 9.0),  # the body: its part is ignored
        )
    )
    assert lc.foot.tolist() == [True, True, False, False, False, False]
    assert lc.support.tolist() == [True, False, False, False, False, False]
    assert lc.side.tolist() == [False, True, False, False, False, False]
    assert lc.force.tolist() == [5.0, 1.0, 0.0, 0.0, 0.0, 0.0]
    assert lc.link == ["", "", "tibia", "", "", ""]
    assert lc.body
    assert not classify_contacts(contacts()).body


def test_a_step_gives_one_touchdown_at_the_first_supporting_contact() -> None:
    t = ContactTracker(lift_ticks=2)
    events = run(t, [stance(), stance(1, 3), stance(1, 3), stance(1, 3), stance(), stance()])
    assert [e[0] for e in events] == [[], [], [], [], [1, 3], []]
    assert all(e[1] == [] for e in events)


def test_a_one_tick_bounce_is_not_a_step() -> None:
    t = ContactTracker(lift_ticks=2)
    events = run(t, [stance(), stance(2), stance(), stance(2), stance()])
    assert all(e == ([], []) for e in events)


def test_a_side_contact_of_an_airborne_foot_is_a_collision_not_a_touchdown() -> None:
    t = ContactTracker(lift_ticks=2)
    side = (4, "foot", SIDE, 1.0)
    frames = [stance(4), stance(4), stance(4, extra=(side,)), stance(4, extra=(side,)), stance()]
    events = run(t, frames)
    assert [e[0] for e in events] == [[], [], [], [], [4]]
    collisions = [c for e in events for c in e[1]]
    assert [(c.leg, c.link) for c in collisions] == [(4, "foot")]  # once per swing
    assert collisions[0].position.tolist() == [15.0, 16.0, 17.0]  # the sixth point's


def test_a_side_contact_of_a_standing_foot_is_no_collision() -> None:
    t = ContactTracker(lift_ticks=2)
    events = run(t, [stance(extra=((5, "foot", SIDE, 1.0),))] * 3)
    assert all(e == ([], []) for e in events)


def test_link_contacts_collide_once_per_step_and_rearm_at_lift_off() -> None:
    t = ContactTracker(lift_ticks=2)
    hit = (6, "tibia", SIDE, 2.0)
    frames = [
        stance(6),
        stance(6),
        stance(6, extra=(hit,)),  # swinging shin hits the step: one event
        stance(6, extra=(hit,)),
        stance(extra=(hit,)),  # lands still touching: no new event
        stance(6),
        stance(6),  # lifts off again: re-armed
        stance(6, extra=((6, "femur", SIDE, 1.0),)),
    ]
    events = run(t, frames)
    collisions = [(k, c.leg, c.link) for k, e in enumerate(events) for c in e[1]]
    assert collisions == [(2, 6, "tibia"), (7, 6, "femur")]
    assert [k for k, e in enumerate(events) if e[0]] == [4]


def test_a_link_contact_in_stance_is_a_collision_too() -> None:
    t = ContactTracker()
    events = run(t, [stance(extra=((2, "coxa", UP, 1.0),))] * 3)
    assert [[(c.leg, c.link) for c in e[1]] for e in events] == [[(2, "coxa")], [], []]


def test_stance_chatter_without_clearance_is_not_a_step() -> None:
    """Compliant servos let a standing foot lose contact for ticks while it stays within a
    fraction of a millimetre of the ground: no lift-off, so no touchdown either."""
    t = ContactTracker(lift_ticks=2)
    low = np.full(6, 0.0005)
    frames = [stance(), stance(4), stance(4), stance(4), stance()]
    assert all(t.update(f, low) == ([], []) for f in frames)
    high = low.copy()
    high[3] = 0.01  # the same leg, really lifted: its next contact is a touchdown
    events = [t.update(f, high) for f in frames]
    assert [e[0] for e in events] == [[], [], [], [], [4]]
