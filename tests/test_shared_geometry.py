"""Geometry: frames, FK and the shared closed-form IK (eq. 15) as properties."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from shared import geometry as g
from shared.config import RobotConfig

CFG = RobotConfig()
angles = st.tuples(st.floats(-1.2, 1.2), st.floats(-1.4, 1.4), st.floats(-2.5, -0.05))


@settings(max_examples=300)
@given(angles)
def test_ik_inverts_fk_over_the_workspace(q: tuple[float, float, float]) -> None:
    q = np.array(q)
    foot = g.leg_fk(CFG, q)
    # The workspace: the foot outside the coxa axis (behind it, atan2 picks the other coxa angle).
    assume(
        np.hypot(foot[0], foot[1]) > 1e-3 and np.cos(q[0]) * foot[0] + np.sin(q[0]) * foot[1] > 0
    )
    q_back, ok = g.leg_ik(CFG, foot)
    assert ok
    np.testing.assert_allclose(g.leg_fk(CFG, q_back), foot, atol=1e-9)
    np.testing.assert_allclose(q_back, q, atol=1e-6)


@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))
def test_out_of_reach_is_never_nan(x: float, y: float, z: float) -> None:
    q, ok = g.leg_ik(CFG, np.array([x, y, z]) * 5)
    assert np.all(np.isfinite(q))
    if np.hypot(np.hypot(x, y) * 5 - CFG.leg.coxa_m, z * 5) > CFG.leg.femur_m + CFG.leg.tibia_m:
        assert not ok


@given(st.lists(st.floats(-3, 3), min_size=18, max_size=18))
def test_body_and_leg_frames_are_inverse(v: list[float]) -> None:
    p = np.array(v).reshape(6, 3)
    np.testing.assert_allclose(g.leg_to_body(CFG, g.body_to_leg(CFG, p)), p, atol=1e-12)


def test_neutral_stance_is_reachable_and_symmetric() -> None:
    feet = g.neutral_feet(CFG)
    q, ok = g.body_ik(CFG, feet)
    assert ok.all()
    np.testing.assert_allclose(g.body_fk(CFG, q), feet, atol=1e-12)
    lo, hi = g.joint_limits(CFG)
    assert np.all((q >= lo) & (q <= hi))
    # The stance is its own mirror image across the body x axis (whatever the numbering).
    mirrored = feet * [1, -1, 1]
    gaps = np.linalg.norm(mirrored[:, None, :] - feet[None, :, :], axis=2).min(axis=1)
    np.testing.assert_allclose(gaps, 0.0, atol=1e-12)


def test_rot_rpy_matches_axis_rotations() -> None:
    r = g.rot_rpy(0.0, 0.0, np.pi / 2)
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    r = g.rot_rpy(0.0, 0.3, 0.0)  # positive pitch tips the nose down (+x goes to -z)
    assert (r @ [1, 0, 0])[2] < 0
    assert np.isclose(g.wrap_angle(3 * np.pi / 2), -np.pi / 2)
