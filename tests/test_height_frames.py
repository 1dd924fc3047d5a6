"""Height adaptation frames: eq. 11 (world -> snapshot body), eq. 12 (body -> camera), the
pinhole model and eq. 13 (camera -> body height), each against its inverse, the paper's
printed form and the camera's sign conventions."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from services.height.frames import (
    CameraMount,
    back_project,
    body_to_camera,
    camera_to_body,
    camera_to_body_height,
    project,
    tilt_rotation,
    world_to_snapshot_body,
)
from shared.config import RobotConfig
from shared.geometry import rot_rpy, rot_z

coord = st.floats(-20.0, 20.0)
yaw = st.floats(-2 * math.pi, 2 * math.pi)
mounts = st.builds(
    CameraMount,
    forward_m=st.floats(-0.2, 0.5),
    height_m=st.floats(0.0, 0.5),
    tilt_rad=st.floats(0.0, math.pi / 2),
    left_imager_m=st.floats(-0.1, 0.1),
)
INTR = np.array([213.5, 215.0, 211.0, 117.0])
DEFAULT_MOUNT = CameraMount.from_config(RobotConfig().camera)


@given(coord, coord, coord, coord, yaw)
def test_eq11_round_trip(xs: float, ys: float, xw: float, yw: float, psi: float) -> None:
    pose = np.array([xs, ys, 0.3, psi])
    body = world_to_snapshot_body(np.array([xw, yw]), pose)
    back = rot_z(psi)[:2, :2] @ body + pose[:2]  # P_w = T + Rz(psi) P_B
    np.testing.assert_allclose(back, [xw, yw], atol=1e-9)
    assert math.isclose(math.hypot(*body), math.hypot(xw - xs, yw - ys), abs_tol=1e-9)


@given(coord, coord, coord, coord, yaw)
def test_eq11_matches_the_paper_x_and_corrected_y(
    xs: float, ys: float, xw: float, yw: float, psi: float
) -> None:
    x_b, y_b = world_to_snapshot_body(np.array([xw, yw]), np.array([xs, ys, 0.0, psi]))
    phi, r = math.atan2(ys, xs), math.hypot(xs, ys)
    paper_x = xw * math.cos(-psi) - yw * math.sin(-psi) - math.cos(phi - psi) * r
    fixed_y = xw * math.sin(-psi) + yw * math.cos(-psi) - math.sin(phi - psi) * r
    assert math.isclose(x_b, paper_x, abs_tol=1e-9)
    assert math.isclose(y_b, fixed_y, abs_tol=1e-9)


def test_eq11_axes() -> None:
    """A body at (1, 2) facing world +y: a point 1 m further north is straight ahead, a point
    1 m west of it is to its left."""
    pose = np.array([1.0, 2.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(
        world_to_snapshot_body(np.array([1.0, 3.0]), pose), [1, 0], atol=1e-12
    )
    np.testing.assert_allclose(
        world_to_snapshot_body(np.array([0.0, 2.0]), pose), [0, 1], atol=1e-12
    )


@given(mounts, st.floats(-1, 2), st.floats(-1, 1), st.floats(-1, 0.5))
def test_eq12_and_eq13_match_the_printed_form(
    mount: CameraMount, x: float, y: float, h: float
) -> None:
    t, li = mount.tilt_rad, mount.left_imager_m
    hl = math.hypot(mount.height_m, mount.forward_m)
    t_hl = math.atan2(mount.height_m, mount.forward_m)
    x_c, y_c, z_c = body_to_camera(np.array([x, y, h]), mount)
    assert math.isclose(x_c, -y + li, abs_tol=1e-12)
    paper_y = math.cos(math.pi / 2 + t) * x - math.sin(math.pi / 2 + t) * h
    paper_y += hl * math.sin(t_hl + t)
    paper_z = math.sin(math.pi / 2 + t) * x + math.cos(math.pi / 2 + t) * h
    paper_z -= hl * math.cos(t_hl + t)
    assert math.isclose(y_c, paper_y, abs_tol=1e-12)
    assert math.isclose(z_c, paper_z, abs_tol=1e-12)
    paper_zb = (
        math.sin(-math.pi / 2 - t) * y_c + math.cos(-math.pi / 2 - t) * z_c + hl * math.sin(t_hl)
    )
    assert math.isclose(float(camera_to_body_height(y_c, z_c, mount)), h, abs_tol=1e-12)
    assert math.isclose(paper_zb, h, abs_tol=1e-12)


@given(mounts, st.floats(0.05, 3.0), st.floats(-0.6, 0.6), st.floats(-0.4, 0.4))
def test_project_then_back_project_returns_the_body_point(
    mount: CameraMount, depth: float, sx: float, sy: float
) -> None:
    """A body point in front of the camera -> pixel + depth -> the same body point."""
    point = camera_to_body(np.array([sx * depth, sy * depth, depth]), mount)
    cam = body_to_camera(point, mount)
    u, v = project(cam, INTR)
    back = camera_to_body(back_project(u, v, cam[2], INTR), mount)
    np.testing.assert_allclose(back, point, atol=1e-9)
    assert math.isclose(cam[2], depth, rel_tol=1e-9)


def test_camera_sign_conventions() -> None:
    """RealSense axes: the optical axis hits the principal point; body-left is image-left
    (smaller u); a nearer floor point is lower in the image (larger v); depth is the
    perpendicular distance along the tilted optical axis."""
    m = DEFAULT_MOUNT
    t = m.tilt_rad
    on_axis = m.origin + 0.4 * np.array([math.cos(t), 0.0, -math.sin(t)])
    u, v = project(body_to_camera(on_axis, m), INTR)
    assert math.isclose(u, INTR[2], abs_tol=1e-9) and math.isclose(v, INTR[3], abs_tol=1e-9)
    left, right = (body_to_camera(np.array([0.4, y, -0.1]), m) for y in (0.1, -0.1))
    assert project(left, INTR)[0] < INTR[2] < project(right, INTR)[0]
    near, far = (body_to_camera(np.array([x, 0.0, -0.1]), m) for x in (0.3, 0.5))
    assert project(near, INTR)[1] > project(far, INTR)[1]
    below = body_to_camera(m.origin + np.array([0.0, 0.0, -1.0]), m)  # straight down
    assert math.isclose(below[2], math.sin(t), abs_tol=1e-12)


@given(roll=st.floats(-0.5, 0.5), pitch=st.floats(-0.5, 0.5))
def test_tilt_rotation_is_the_body_attitude_of_the_shared_convention(
    roll: float, pitch: float
) -> None:
    """R_t = Ry(pitch) Rx(roll) (shared.geometry.rot_rpy without yaw), vectorised; level = I."""
    r = tilt_rotation(np.array([[roll, pitch], [0.0, 0.0]]))
    np.testing.assert_allclose(r[0], rot_rpy(roll, pitch, 0.0), atol=1e-12)
    np.testing.assert_allclose(r[1], np.eye(3), atol=0)
    nose = r[0] @ np.array([1.0, 0.0, 0.0])  # a positive pitch lowers the nose
    assert math.copysign(1.0, -nose[2]) == math.copysign(1.0, pitch) or pitch == 0.0
