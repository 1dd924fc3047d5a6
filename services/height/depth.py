"""Depth images as the camera delivers them (Z16: uint16 counts of the depth scale, 0 = no
return, never a depth): optional filters (camera.median_filter_px, camera.fill_holes; both off
by default) and bilinear sampling at sub-pixel positions. README.md, "Depth images".
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

# OpenCV's median blur takes 16-bit images only up to a 5 x 5 kernel.
_CV_MEDIAN_MAX_PX = 5


def median_filter(depth: np.ndarray, kernel_px: int) -> np.ndarray:
    """Median of each `kernel_px` x `kernel_px` neighbourhood (px, odd; 0 = off) of a uint16
    image, edge pixels replicated: OpenCV up to 5, the same median in numpy above (cv2 refuses
    16-bit images there)."""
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
    """Fill each 0 pixel with the farthest valid depth among its 8 neighbours (one pass; the
    RealSense `farest_from_around` mode: it never invents a nearer obstacle)."""
    farthest = cv2.dilate(depth, np.ones((3, 3), np.uint8))  # 3 x 3 max; zeros never win
    return np.where(depth == 0, farthest, depth)


def prepare_depth(depth: np.ndarray, median_px: int, holes: bool) -> np.ndarray:
    """The depth image a snapshot keeps: median first (it removes speckle that hole filling
    would spread), then hole filling."""
    out = median_filter(depth, median_px)
    return fill_holes(out) if holes else out


def _neighbours(
    flat_depth: np.ndarray, width: int, height: int, image: np.ndarray, u: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The four pixels (counts, float64, stacked c00 c01 c10 c11) that bilinear sampling blends
    at (u, v) (px) of image `image` (see `sample_bilinear`), whether all four are inside the
    image, and floor(u), floor(v)."""
    u0, v0 = np.floor(u), np.floor(v)
    with np.errstate(invalid="ignore"):  # NaN positions (masked by the caller) cast to junk
        iu = np.clip(u0, 0, width - 2).astype(np.intp)
        iv = np.clip(v0, 0, height - 2).astype(np.intp)
    inside = (iu == u0) & (iv == v0)  # unclipped: all four neighbours are in the image
    base = (image * height + iv) * width + iu
    c = np.stack([flat_depth[base + k] for k in (0, 1, width, width + 1)]).astype(np.float64)
    return c, inside, u0, v0


def sample_bilinear(
    flat_depth: np.ndarray, width: int, height: int, image: np.ndarray, u: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear depth (counts) at pixel positions (u, v) (px) of image index `image` in the
    raveled (N, height, width) stack `flat_depth`; image, u, v broadcast together. Returns
    (depth, valid): valid where all four neighbours are inside the image and none is 0."""
    (c00, c01, c10, c11), inside, u0, v0 = _neighbours(flat_depth, width, height, image, u, v)
    valid = inside & (c00 > 0) & (c01 > 0) & (c10 > 0) & (c11 > 0)
    fu, fv = u - u0, v - v0
    top = c00 + fu * (c01 - c00)
    bottom = c10 + fu * (c11 - c10)
    return top + fv * (bottom - top), valid


def bilinear_spread(
    flat_depth: np.ndarray, width: int, height: int, image: np.ndarray, u: np.ndarray, v: np.ndarray
) -> np.ndarray:
    """The largest less the smallest (counts) of the four neighbours that `sample_bilinear`
    blends at (u, v) (px) of image `image` (0 where they are not all inside the image)."""
    c, inside, _, _ = _neighbours(flat_depth, width, height, image, u, v)
    return np.where(inside, c.max(axis=0) - c.min(axis=0), 0.0)
