"""Foothold prediction (eqs. 6-10) and the drift correction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from services.planner.estimator import PoseEstimator
from services.planner.footholds import auxiliary_angle, frame_feet, predict_footholds
from services.planner.plane import rot2
from shared.geometry import TRIPOD_A, TRIPOD_B

coord = st.floats(-0.5, 0.5)
point = st.tuples(coord, coord).map(np.array)


@settings(max_examples=100, deadline=None)
@given(
    origin=point,
    axis=point,
    feet=st.lists(point, min_size=1, max_size=6).map(np.array),
    yaw=st.floats(-math.pi, math.pi),
    shift=point.map(lambda p: 10 * p),
)
def test_a_rigid_transform_is_recovered_exactly(
    origin: np.ndarray, axis: np.ndarray, feet: np.ndarray, yaw: float, shift: np.ndarray
) -> None:
    assume(np.linalg.norm(axis - origin) > 0.02)  # two distinct support feet
    r = rot2(yaw)
    world = predict_footholds(origin, axis, r @ origin + shift, r @ axis + shift, feet)
    assert world == pytest.approx(feet @ r.T + shift, abs=1e-9)


@pytest.mark.parametrize(("support", "frame"), [(TRIPOD_A, (3, 5)), (TRIPOD_B, (2, 6))])
def test_frame_feet_per_tripod(support: tuple, frame: tuple) -> None:
    """Origin 3 and axis 5 when 1, 3, 5 support; origin 2 and axis 6 when 2, 4, 6 support."""
    assert frame_feet(support) == frame
    assert set(frame) <= set(support)


@pytest.mark.parametrize(
    ("d", "angle_deg"), [((1, 0), 0), ((0, 1), 90), ((-1, 0), 180), ((0, -1), -90), ((1, 1), 45)]
)
def test_auxiliary_angle_is_measured_from_x_with_atan2(d: tuple, angle_deg: float) -> None:
    o = np.array([0.3, -0.2])
    assert auxiliary_angle(o, o + np.array(d)) == pytest.approx(math.radians(angle_deg))


def test_the_printed_dx_over_dy_angle_with_these_rotations_is_not_rigid() -> None:
    """Why the convention is fixed: tan(psi) = dx/dy (from the y axis) fed to eqs. 7 and 9
    rotates the wrong way once the body is turned."""
    origin, axis, foot, yaw = np.array([0.0, 0.0]), np.array([0.0, 0.3]), np.array([0.2, 0.1]), 0.4
    r = rot2(yaw)

    def from_y(a: np.ndarray, b: np.ndarray) -> float:
        return math.atan2(b[0] - a[0], b[1] - a[1])

    printed = rot2(from_y(r @ origin, r @ axis)) @ rot2(-from_y(origin, axis)) @ foot
    assert np.linalg.norm(printed - r @ foot) > 0.05
    assert predict_footholds(origin, axis, r @ origin, r @ axis, foot[None])[0] == pytest.approx(
        r @ foot
    )


def test_drift_correction_places_touchdowns_from_the_pose_estimate() -> None:
    """Landed feet get their world positions from the current estimate, not the prediction,
    and the estimate then carries on from them without a jump."""
    est = PoseEstimator()
    feet = np.column_stack([np.linspace(-0.2, 0.2, 6), np.linspace(0.1, -0.1, 6), np.full(6, -0.1)])
    est.initialise(np.array([1.0, 2.0, 0.3]), feet[:, :2])
    support = np.array([True, False, True, False, True, False])
    ground = np.zeros(6)
    pose = est.pose(feet, support, ground)
    drifted = pose + np.array([0.02, -0.01, 0.0, 0.05])  # e.g. pulled by an LPS fix
    est.correct(pose, drifted)
    landed = np.array([1, 3, 5])
    est.place(landed, feet, est.pose(feet, support, ground))
    c, s = math.cos(drifted[3]), math.sin(drifted[3])
    want = feet[landed, :2] @ np.array([[c, -s], [s, c]]).T + drifted[:2]
    assert est.world_xy[landed] == pytest.approx(want)
    assert est.pose(feet, ~support, ground) == pytest.approx(drifted)
