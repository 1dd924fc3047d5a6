"""Pose estimate: legged odometry fit, LPS and IMU corrections."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.planner.estimator import PoseEstimator, filter_gain, fit_rigid_2d
from services.planner.plane import to_world
from shared.geometry import wrap_angle

FEET = np.array(
    [[0.21, -0.15], [0.0, -0.23], [-0.21, -0.15], [-0.21, 0.15], [0.0, 0.23], [0.21, 0.15]]
)


@settings(max_examples=100, deadline=None)
@given(
    x=st.floats(-50, 50),
    y=st.floats(-50, 50),
    yaw=st.floats(-math.pi + 1e-6, math.pi),
    legs=st.sampled_from([[0, 2, 4], [1, 3, 5], list(range(6)), [0, 3]]),
)
def test_fit_recovers_a_rigid_pose(x: float, y: float, yaw: float, legs: list) -> None:
    pose = np.array([x, y, yaw])
    fitted = fit_rigid_2d(FEET[legs], to_world(pose, FEET[legs]))
    assert fitted[:2] == pytest.approx(pose[:2], abs=1e-9)
    assert wrap_angle(fitted[2] - yaw) == pytest.approx(0.0, abs=1e-9)  # +-pi alike


def test_fit_is_least_squares_under_noise() -> None:
    rng = np.random.default_rng(3)
    pose = np.array([1.0, -2.0, 0.7])
    world = to_world(pose, FEET) + rng.normal(0, 0.002, FEET.shape)
    fitted = fit_rigid_2d(FEET, world)
    residual = np.sum((to_world(fitted, FEET) - world) ** 2)
    for dp in np.eye(3) * 1e-4:  # any nearby pose fits worse
        assert np.sum((to_world(fitted + dp, FEET) - world) ** 2) > residual
        assert np.sum((to_world(fitted - dp, FEET) - world) ** 2) > residual


def make_estimator(pose_xyyaw: np.ndarray) -> tuple[PoseEstimator, np.ndarray, np.ndarray]:
    est = PoseEstimator()
    est.initialise(pose_xyyaw, FEET)
    feet = np.column_stack([FEET, np.full(6, -0.1)])
    return est, feet, np.zeros(6)


def test_odometry_z_is_mean_support_world_z_minus_body_z() -> None:
    est, feet, _ = make_estimator(np.array([0.0, 0.0, 0.0]))
    ground = np.array([0.0, 0.03, 0.0, 0.03, 0.0, 0.03])
    feet[:, 2] = ground - 0.1
    feet[1, 2] -= 0.01  # a support foot pushed down 1 cm lifts the body 1/3 cm (mean)
    support = np.array([False, True, False, True, False, True])
    assert est.pose(feet, support, ground)[2] == pytest.approx(0.1 + 0.01 / 3)


def test_lps_fixes_pull_the_estimate_with_the_filter_gain() -> None:
    est, feet, ground = make_estimator(np.array([0.0, 0.0, 0.0]))
    support = np.ones(6, dtype=bool)
    fix = np.array([0.05, -0.02, 0.13])
    k = filter_gain(0.1, 0.3)
    gap = []
    for _ in range(30):
        pose = est.pose(feet, support, ground)
        gap.append(np.linalg.norm(fix - pose[:3]))
        est.correct_lps(pose, fix, k)
    assert gap[1] == pytest.approx((1 - k) * gap[0])
    assert gap[-1] < 1e-3 * gap[0]
    final = est.pose(feet, support, ground)
    assert final[3] == pytest.approx(0.0)  # the fix has no yaw
    assert est.pose(feet, np.array([1, 0, 1, 0, 1, 0], bool), ground) == pytest.approx(final)


@pytest.mark.parametrize(("start_deg", "imu_deg"), [(179.0, -179.0), (-179.0, 179.0), (10.0, 30.0)])
def test_imu_yaw_is_followed_the_short_way(start_deg: float, imu_deg: float) -> None:
    est, feet, ground = make_estimator(np.array([0.5, 0.5, math.radians(start_deg)]))
    support = np.ones(6, dtype=bool)
    pose = est.pose(feet, support, ground)
    est.correct_yaw(pose, math.radians(imu_deg), 0.5)
    new = est.pose(feet, support, ground)
    err = (imu_deg - start_deg + 180) % 360 - 180
    turned = (math.degrees(new[3] - pose[3]) + 180) % 360 - 180
    assert turned == pytest.approx(err / 2)
    assert new[:3] == pytest.approx(pose[:3])  # yaw turns about the body origin


@pytest.mark.parametrize(
    ("dt", "tau", "k"), [(0.1, 0.0, 1.0), (0.02, 0.3, 1 - math.exp(-0.02 / 0.3))]
)
def test_filter_gain(dt: float, tau: float, k: float) -> None:
    assert filter_gain(dt, tau) == pytest.approx(k)
