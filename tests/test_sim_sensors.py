"""Sensor models: rates, faults, IMU, LPS, depth camera geometry and the Z16 conversion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.sim import sensors
from shared.config import Camera
from shared.geometry import rot_rpy

angles = st.floats(-1.2, 1.2)


@given(st.floats(1.0, 90.0), st.sampled_from([20.0, 50.0, 100.0]), st.integers(50, 400))
def test_sample_due_keeps_the_mean_rate(rate: float, control: float, n: int) -> None:
    period = 1.0 / control
    due = [k for k in range(n) if sensors.sample_due(k, period, rate)]
    assert due[0] == 0
    expected = min(rate, control) * n * period
    assert abs(len(due) - expected) <= 1.0


def test_sample_due_at_10_of_50_hz_is_every_fifth_tick() -> None:
    assert [k for k in range(21) if sensors.sample_due(k, 0.02, 10.0)] == [0, 5, 10, 15, 20]


def test_faults_are_active_from_start_for_their_duration() -> None:
    events = [{"t_s": 1.0, "type": "lps_dropout", "duration_s": 2.0}]
    events.append({"t_s": 2.5, "type": "imu_dropout", "duration_s": 1.0})
    assert sensors.active_faults(events, 0.99) == set()
    assert sensors.active_faults(events, 1.0) == {"lps_dropout"}
    assert sensors.active_faults(events, 2.9) == {"lps_dropout", "imu_dropout"}
    assert sensors.active_faults(events, 3.0) == {"imu_dropout"}
    assert sensors.active_faults(events, 3.5) == set()


@given(angles, angles, st.floats(-math.pi, math.pi))
def test_accelerometer_at_rest_reads_g_up_in_the_body_frame(r: float, p: float, y: float) -> None:
    rpy = np.array([r, p, y])
    f = sensors.specific_force(np.zeros(3), np.zeros(3), 0.02, rot_rpy(*rpy), 9.81)
    assert np.allclose(rot_rpy(*rpy) @ f, [0.0, 0.0, 9.81])


def test_accelerometer_adds_the_acceleration() -> None:
    f = sensors.specific_force(np.zeros(3), np.array([0.02, 0.0, 0.0]), 0.02, np.eye(3), 9.81)
    assert np.allclose(f, [1.0, 0.0, 9.81])
    # Yawed 90 deg: world +x is body -y.
    yawed = rot_rpy(0.0, 0.0, np.pi / 2)
    f = sensors.specific_force(np.zeros(3), np.array([0.02, 0, 0]), 0.02, yawed, 0.0)
    assert np.allclose(f, [0.0, -1.0, 0.0])


def test_imu_noise_is_seeded_and_has_its_sigma() -> None:
    def run(seed: int) -> np.ndarray:
        rng = sensors.sensor_rngs(seed, 3)[0]
        return np.array(
            [
                sensors.imu_reading(
                    rng, np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), 0.01, 0.02
                ).rpy
                for _ in range(4000)
            ]
        )

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.std(a, axis=0) == pytest.approx([0.01] * 3, rel=0.05)


def test_imu_gyro_is_in_the_body_frame_and_yaw_wraps() -> None:
    rng = np.random.default_rng(0)
    rpy = np.array([0.0, 0.0, np.pi / 2])
    r = sensors.imu_reading(rng, rpy, rot_rpy(*rpy), np.array([1.0, 0, 0]), np.zeros(3), 0.0, 0.0)
    assert np.allclose(r.gyro, [0.0, -1.0, 0.0])
    rpy = np.array([0.0, 0.0, 3.14159])
    r = sensors.imu_reading(rng, rpy, rot_rpy(*rpy), np.zeros(3), np.zeros(3), 0.01, 0)
    assert -np.pi < r.rpy[2] <= np.pi


def test_sensor_streams_are_independent_and_reproducible() -> None:
    a = [g.normal(size=5) for g in sensors.sensor_rngs(7, 3)]
    b = [g.normal(size=5) for g in sensors.sensor_rngs(7, 3)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], a[1])


def test_lps_noise_is_seeded_with_its_sigma() -> None:
    fixes = np.array(
        [sensors.lps_position(np.random.default_rng(s), np.ones(3), 0.005) for s in range(3000)]
    )
    assert np.allclose(fixes.mean(axis=0), 1.0, atol=0.0005)
    assert np.std(fixes, axis=0) == pytest.approx([0.005] * 3, rel=0.06)


# --- depth camera -------------------------------------------------------------------------

CAM = Camera(cx_px=180.0, cy_px=100.0, fx_px=200.0, fy_px=230.0)


def test_camera_on_a_level_body_looks_ahead_pitched_down() -> None:
    eye, r = sensors.camera_pose(CAM, np.array([1.0, 2.0, 0.1]), np.eye(3))
    assert np.allclose(eye, [1.0 + CAM.forward_m, 2.0 + CAM.left_imager_m, 0.1 + CAM.height_m])
    t = math.radians(CAM.tilt_deg)
    assert np.allclose(r[:, 2], [math.cos(t), 0.0, -math.sin(t)])  # forward and down
    assert np.allclose(r[:, 0], [0.0, -1.0, 0.0])  # image right = body right
    assert np.allclose(r.T @ r, np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)


@given(angles, angles, st.floats(-math.pi, math.pi))
def test_camera_moves_and_tilts_with_the_body(r: float, p: float, y: float) -> None:
    pos = np.array([0.3, -0.2, 0.15])
    eye, rot = sensors.camera_pose(CAM, pos, rot_rpy(r, p, y))
    eye0, rot0 = sensors.camera_pose(CAM, np.zeros(3), np.eye(3))
    body = rot_rpy(r, p, y)
    assert np.allclose(eye, pos + body @ eye0) and np.allclose(rot, body @ rot0)


def _pixel(view: list[float], proj: list[float], point: np.ndarray) -> tuple[float, float, float]:
    """Project a world point like TinyRenderer: (column, row from the top, depth buffer value);
    it samples pixel (u, v) at window coordinates (u, H - 1 - v)."""
    v, pr = np.array(view).reshape(4, 4).T, np.array(proj).reshape(4, 4).T
    clip = pr @ v @ np.append(point, 1.0)
    ndc = clip[:3] / clip[3]
    w, h = CAM.width_px, CAM.height_px
    return (ndc[0] + 1) * w / 2, h - 1 - (ndc[1] + 1) * h / 2, (ndc[2] + 1) / 2


@given(st.floats(-0.8, 0.8), st.floats(-0.5, 0.5), st.floats(0.2, 2.9), angles, angles, angles)
def test_projection_matches_the_pinhole_intrinsics(
    a: float, b: float, z: float, r: float, p: float, y: float
) -> None:
    eye, rot = sensors.camera_pose(CAM, np.array([0.5, 0.1, 0.2]), rot_rpy(r, p, y))
    point_cam = np.array([a * z, b * z, z])  # optical frame: x right, y down, z forward
    col, row, d = _pixel(
        sensors.view_matrix(eye, rot), sensors.projection_matrix(CAM), eye + rot @ point_cam
    )
    assert col == pytest.approx(CAM.fx_px * a + CAM.cx_px, abs=1e-6)
    assert row == pytest.approx(CAM.fy_px * b + CAM.cy_px, abs=1e-6)
    near, far = sensors.clip_planes(CAM)
    assert sensors.depth_buffer_to_z(d, near, far) == pytest.approx(z, rel=1e-9)


def test_clip_planes_lie_outside_the_valid_range() -> None:
    near, far = sensors.clip_planes(CAM)
    assert near < CAM.min_range_m and far > CAM.max_range_m
    assert sensors.depth_buffer_to_z(np.array([0.0, 1.0]), near, far) == pytest.approx([near, far])


def test_z16_is_millimetres_with_zero_outside_the_range() -> None:
    z = np.array([[0.1, 0.17, 0.5004, 1.2346], [2.9995, 3.0, 3.0001, 5.0]])
    assert sensors.depth_to_z16(z, 0.17, 3.0).tolist() == [[0, 170, 500, 1235], [3000, 3000, 0, 0]]
    assert sensors.depth_to_z16(z, 0.17, 3.0).dtype == np.dtype("<u2")


def test_stereo_noise_grows_with_z_squared_and_is_seeded() -> None:
    z = np.full((200, 200), 1.0)
    z[100:] = 2.0
    noisy = sensors.stereo_noise(np.random.default_rng(3), z, 200.0, 0.05, 0.08)
    again = sensors.stereo_noise(np.random.default_rng(3), z, 200.0, 0.05, 0.08)
    assert np.array_equal(noisy, again)
    rms = 1.0 * 0.08 / (200.0 * 0.05)
    assert np.std(noisy[:100] - 1.0) == pytest.approx(rms, rel=0.03)
    assert np.std(noisy[100:] - 2.0) == pytest.approx(4 * rms, rel=0.03)
    assert sensors.stereo_noise(np.random.default_rng(3), z, 200.0, 0.05, 0.0) is z
    z32 = z.astype(np.float32)  # the renderer's type is kept
    assert sensors.stereo_noise(np.random.default_rng(3), z32, 200.0, 0.05, 0.08).dtype == z32.dtype
