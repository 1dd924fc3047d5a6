"""Depth images as the camera delivers them: optional filters (config camera.median_filter_px,
camera.fill_holes; both off by default, so holes stay 0) and sampling at sub-pixel positions.

Z16 convention: uint16 counts of `depth_scale_m` (1 mm), 0 = no return (too near, too far,
no texture). A 0 is never a depth: it never enters an average, it makes the sample invalid.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

# OpenCV's median blur takes 16-bit images only up to a 5 x 5 kernel.
_CV_MEDIAN_MAX_PX = 5


def median_filter(depth: np.ndarray, kernel_px: int) -> np.ndarray:
    """Median of each kernel x kernel neighbourhood (edge pixels replicated); 0 = off.

    3 and 5 go through OpenCV; 7 through the same median in numpy (exact, ~60 ms at 424 x 240),
    because cv2.medianBlur refuses 16-bit images above 5.
    """
    if kernel_px == 0:
        return depth
    if kernel_px <= _CV_MEDIAN_MAX_PX:
        return cv2.medianBlur(np.ascontiguousarray(depth), kernel_px)
    return median_filter_numpy(depth, kernel_px)


def median_filter_numpy(depth: np.ndarray, kernel_px: int) -> np.ndarray:
    """The same median as cv2.medianBlur (replicated border), for any odd kernel."""
    r = kernel_px // 2
    windows = sliding_window_view(np.pad(depth, r, mode="edge"), (kernel_px, kernel_px))
    flat = windows.reshape(*depth.shape, kernel_px * kernel_px)
    mid = kernel_px * kernel_px // 2
    return np.partition(flat, mid, axis=-1)[..., mid]


def fill_holes(depth: np.ndarray) -> np.ndarray:
    """Fill each 0 pixel with the farthest valid depth among its 8 neighbours (one pass).

    Like the RealSense hole-filling filter's `farest_from_around` mode: the farthest
    neighbour never invents an obstacle nearer than what the camera saw. Pinholes and thin
    cracks close; a wide no-return region (out of range, no texture) stays 0 but for its rim.
    """
    farthest = cv2.dilate(depth, np.ones((3, 3), np.uint8))  # 3 x 3 max; zeros never win
    return np.where(depth == 0, farthest, depth)


def prepare_depth(depth: np.ndarray, median_px: int, holes: bool) -> np.ndarray:
    """The depth image a snapshot keeps: median first (it removes speckle that hole filling
    would spread), then hole filling."""
    out = median_filter(depth, median_px)
    return fill_holes(out) if holes else out


def sample_bilinear(
    flat_depth: np.ndarray, width: int, height: int, image: np.ndarray, u: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear depth (in counts) at pixel positions (u, v) of image `image` in a stack.

    flat_depth is the stack (N, height, width) raveled; image, u, v broadcast together.
    Returns (depth, valid): valid where all four neighbours are inside the image and none is
    0 (a hole next to the sample would pull the average towards the camera).
    """
    u0, v0 = np.floor(u), np.floor(v)
    with np.errstate(invalid="ignore"):  # NaN positions (masked by the caller) cast to junk
        iu = np.clip(u0, 0, width - 2).astype(np.intp)
        iv = np.clip(v0, 0, height - 2).astype(np.intp)
    inside = (iu == u0) & (iv == v0)  # unclipped: all four neighbours are in the image
    base = (image * height + iv) * width + iu
    c00, c01, c10, c11 = (flat_depth[base + k].astype(np.float64) for k in (0, 1, width, width + 1))
    valid = inside & (c00 > 0) & (c01 > 0) & (c10 > 0) & (c11 > 0)
    fu, fv = u - u0, v - v0
    top = c00 + fu * (c01 - c00)
    bottom = c10 + fu * (c11 - c10)
    return top + fv * (bottom - top), valid
