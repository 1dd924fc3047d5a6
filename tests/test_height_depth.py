"""Depth handling like the camera: the optional median filter and hole filling (off by
default, holes stay 0) and bilinear sampling that never averages a 0 in."""

from __future__ import annotations

import numpy as np
import pytest

from services.height.depth import (
    bilinear_spread,
    fill_holes,
    median_filter,
    median_filter_numpy,
    prepare_depth,
    sample_bilinear,
)

RNG = np.random.default_rng(3)
IMAGE = RNG.integers(0, 3000, (30, 41)).astype(np.uint16)


@pytest.mark.parametrize("k", [3, 5])
def test_opencv_median_equals_the_numpy_median(k: int) -> None:
    np.testing.assert_array_equal(median_filter(IMAGE, k), median_filter_numpy(IMAGE, k))


def test_median_7_is_the_exact_median_of_each_window() -> None:
    out = median_filter(IMAGE, 7)
    padded = np.pad(IMAGE, 3, mode="edge")
    for r, c in [(0, 0), (15, 20), (29, 40), (3, 37)]:
        assert out[r, c] == np.median(padded[r : r + 7, c : c + 7])


def test_median_removes_speckle_holes() -> None:
    depth = np.full((20, 20), 800, np.uint16)
    depth[5, 5] = depth[12, 3] = 0
    depth[9, 9] = 2000
    np.testing.assert_array_equal(median_filter(depth, 3), 800)


def test_fill_holes_takes_the_farthest_neighbour_and_leaves_wide_holes() -> None:
    depth = np.full((20, 20), 500, np.uint16)
    depth[4, 6] = 700
    depth[5, 5] = 0  # a pinhole next to the 700
    depth[10:18, 10:18] = 0  # a wide no-return region
    out = fill_holes(depth)
    assert out[5, 5] == 700
    assert (out[10:18, 10:18][1:-1, 1:-1] == 0).all()  # the inside stays unknown
    assert (out[10, 10:18] == 500).all()  # its rim is filled
    assert (out[depth > 0] == depth[depth > 0]).all()  # valid pixels are untouched


def test_filters_are_off_by_default() -> None:
    depth = IMAGE.copy()
    depth[3, 4] = 0
    out = prepare_depth(depth, 0, False)
    np.testing.assert_array_equal(out, depth)
    assert out[3, 4] == 0
    assert prepare_depth(depth, 3, True).min() > 0


def test_bilinear_sampling_and_its_validity() -> None:
    a = np.array([[100, 200, 300], [400, 500, 0]], np.uint16)
    stack = np.stack([a, a + 1000 * (a > 0)])
    flat = stack.reshape(-1)
    u = np.array([0.5, 0.0, 1.0, 1.5, -0.1, 0.5, 2.0])
    v = np.array([0.5, 0.0, 0.0, 0.5, 0.0, 1.0, 0.0])
    got, ok = sample_bilinear(flat, 3, 2, np.zeros(7, int), u, v)
    # (1, 0) sits on the 200 but its 2 x 2 neighbourhood holds the 0: invalid all the same
    np.testing.assert_array_equal(ok, [True, True, False, False, False, False, False])
    np.testing.assert_allclose(got[:2], [300.0, 100.0])
    got, ok = sample_bilinear(flat, 3, 2, np.array([1]), np.array([0.25]), np.array([0.5]))
    assert ok[0] and np.isclose(got[0], 1275.0)  # rows 1125 and 1425, half way


def test_the_spread_of_a_bilinear_sample_is_that_of_its_four_pixels() -> None:
    a = np.array([[100, 200, 300], [400, 500, 0]], np.uint16)
    stack = np.stack([a, 2 * a])
    u = np.array([0.5, 0.0, 1.5, 2.0, -0.1])
    v = np.array([0.5, 0.0, 0.5, 0.0, 0.0])
    got = bilinear_spread(stack.reshape(-1), 3, 2, np.zeros(5, int), u, v)
    np.testing.assert_array_equal(got, [400.0, 400.0, 500.0, 0.0, 0.0])  # the last two: outside
    got = bilinear_spread(stack.reshape(-1), 3, 2, np.array([1]), np.array([0.5]), np.array([0.5]))
    assert got[0] == 800.0
