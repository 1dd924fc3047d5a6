"""The figures the height service's docs state (services/height/README.md, docs/decisions.md),
checked against the real core with config/phantomx.yaml and analytic depth images."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
from conftest import ROOT

from services.height.depth import sample_bilinear
from services.height.frames import CameraMount, body_to_camera, project
from services.height.ring import PoseHistory, SnapshotRing
from services.height.search import SHADOW_FACTOR, Sweep, shadow_edge, terrain_heights
from services.height.synthetic import Intrinsics, box_on_floor, render_depth
from shared.config import load_config

# The figures these docs state were measured on the PhantomX-like robot (config/phantomx.yaml,
# the default until issue 13): they are checked on it.
CFG = load_config(ROOT / "config" / "phantomx.yaml")
MOUNT = CameraMount.from_config(CFG.camera)
INTR = Intrinsics(
    CFG.camera.width_px,
    CFG.camera.height_px,
    CFG.camera.fx_px,
    CFG.camera.fy_px,
    CFG.camera.cx_px,
    CFG.camera.cy_px,
)
SWEEP = Sweep(-CFG.gait.body_height_m)
CANDIDATES = SWEEP.heights()
POSE = np.array([0.0, 0.0, CFG.gait.body_height_m, 0.0])  # level body over a floor at z = 0
BOX = box_on_floor(0.40, 0.0, 0.16, 0.20, 0.05)  # 50 mm, far top edge at x = 0.48 m


def depth_image(boxes: tuple = (), attitude: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    return render_depth(POSE, MOUNT, INTR, boxes, CFG.camera.min_range_m, attitude=attitude)


def crossing_step(x: float, boxes: tuple = ()) -> tuple[float, bool]:
    """The residual jump (m) at the first crossing from above over body point (x, 0), and
    whether `shadow_edge` calls it a shadow's edge (the steps of `crossing_heights`)."""
    depth = depth_image(boxes)
    points = np.stack([np.full_like(CANDIDATES, x), 0.0 * CANDIDATES, CANDIDATES], axis=-1)
    cam = body_to_camera(points, MOUNT)
    u, v = project(cam, INTR.array)
    image = np.zeros(len(CANDIDATES), np.intp)
    counts, ok = sample_bilinear(depth.reshape(-1), INTR.width, INTR.height, image, u, v)
    measured = counts * 0.001
    residual = measured - cam[:, 2]
    j = int(np.flatnonzero(ok & (residual < 0)).max())
    jump = residual[j + 1] - residual[j]
    edge = shadow_edge(
        np.array(jump), measured[j], CANDIDATES[j], np.array(SWEEP.step_m), MOUNT.origin[2]
    )
    return float(jump), bool(edge)


def test_a_level_floor_0_4_m_ahead_steps_the_residual_by_5_8_mm_under_its_8_7_mm_bound() -> None:
    """README "The search": (z_c / D) dh to first order, D = 0.16 m, z_c = 0.31 m; the bound
    (depth / D + 1) dh; SHADOW_FACTOR times the bound is not a shadow."""
    jump, edge = crossing_step(0.40)
    assert jump == pytest.approx(0.0058, abs=0.0003)
    assert not edge
    camera_over_floor = MOUNT.origin[2] + CFG.gait.body_height_m
    assert camera_over_floor == pytest.approx(0.16)
    z_c = body_to_camera(np.array([0.40, 0.0, -CFG.gait.body_height_m]), MOUNT)[2]
    assert z_c == pytest.approx(0.31, abs=0.005)
    assert jump == pytest.approx(z_c / camera_over_floor * SWEEP.step_m, rel=0.05)
    bound = (z_c / camera_over_floor + 1.0) * SWEEP.step_m
    assert bound == pytest.approx(0.0087, abs=0.0002)
    at = np.array(SHADOW_FACTOR * bound)
    assert at == pytest.approx(0.0174, abs=0.0004)
    step = np.array(SWEEP.step_m)
    floor_z = -CFG.gait.body_height_m
    assert not shadow_edge(at * 0.99, z_c, floor_z, step, MOUNT.origin[2])
    assert shadow_edge(at * 1.01, z_c, floor_z, step, MOUNT.origin[2])


@pytest.mark.parametrize("x", [0.482, 0.50, 0.56])
def test_the_shadow_of_a_50_mm_box_jumps_by_about_160_mm(x: float) -> None:
    jump, edge = crossing_step(x, (BOX,))
    assert jump == pytest.approx(0.160, abs=0.005)
    assert edge


def test_a_3_deg_pitch_moves_the_height_0_4_m_ahead_by_21_mm_unless_the_snapshot_has_it() -> None:
    """README "A tilted body": 0.4 sin(3 deg) = 21 mm read as level; within 1 mm with it."""
    xy = np.array([[0.40, 0.0]])
    for pitch_deg in (3.0, -3.0):
        tilt = (0.0, math.radians(pitch_deg))
        ring = SnapshotRing()
        ring.push(depth_image(attitude=tilt), 0.001, INTR.array, POSE, 0.0, attitude=tilt)
        snaps = ring.view()
        tilted = terrain_heights(xy, snaps, MOUNT, CANDIDATES)
        as_level = dataclasses.replace(snaps, attitude=np.zeros((1, 2)))
        level = terrain_heights(xy, as_level, MOUNT, CANDIDATES)
        assert tilted.valid[0] and level.valid[0]
        assert abs(tilted.height[0]) < 0.001
        want = 0.40 * math.sin(math.radians(pitch_deg))
        assert level.height[0] == pytest.approx(want, abs=0.001)
        assert abs(want) == pytest.approx(0.021, abs=0.0005)


def test_opencv_refuses_a_16_bit_median_above_5_px() -> None:
    """depth.py: why a 7 px median runs in numpy."""
    image = np.ones((16, 16), np.uint16)
    cv2.medianBlur(image, 5)
    with pytest.raises(cv2.error):
        cv2.medianBlur(image, 7)


def test_a_stamp_one_period_past_the_history_is_within_a_one_period_tolerance() -> None:
    """ring._STAMP_EPS: 1.1 - 1.0 > 0.1 in floats, yet it counts as one 0.1 s period."""
    assert 1.1 - 1.0 > 0.1
    history = PoseHistory()
    history.add(1.0, np.array([1.0, 2.0, 0.1, 0.0]))
    assert history.at(1.1, 0.1) is not None
    assert history.at(1.11, 0.1) is None
