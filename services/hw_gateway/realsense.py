"""RealSense depth camera -> DepthImage (sensors/depth).

pyrealsense2 is imported only when the camera is opened, so the gateway runs without it
(`--no-camera`, or the camera reported missing). The pipeline streams Z16 at
camera.width_px x camera.height_px; the D4xx offers only some frame rates, so it streams at the
lowest offered rate at or above camera.rate_hz and publishes at camera.rate_hz. Filters, in
librealsense's recommended order: decimation (hardware.depth_decimation), threshold to
[camera.min_range_m, camera.max_range_m] (always: closer or farther reads 0, as in the sim),
spatial and temporal in disparity space (hardware.depth_*_filter), hole filling
(camera.fill_holes). camera.median_filter_px is the sim's alone. Intrinsics come from each output
frame's stream profile (decimation changes them), not from the config.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any, Protocol

import numpy as np

from shared.config import RobotConfig
from shared.messages import DepthImage

STREAM_RATES_HZ = (6, 15, 30, 60, 90)  # what the D4xx depth sensor offers
_NO_PACKAGE = (
    "the camera needs the pyrealsense2 package (pip install pyrealsense2, or librealsense's "
    "Python bindings on a Jetson); run with --no-camera to go without"
)


class Intrinsics(Protocol):
    """What DepthImage needs of `rs.intrinsics`."""

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float


def load_pyrealsense() -> ModuleType:
    try:
        return importlib.import_module("pyrealsense2")
    except ImportError:
        raise RuntimeError(_NO_PACKAGE) from None


def stream_rate_hz(rate_hz: float) -> int:
    """The lowest stream rate the sensor offers that is at least `rate_hz`."""
    return next((r for r in STREAM_RATES_HZ if r >= rate_hz), STREAM_RATES_HZ[-1])


def depth_image(
    stamp: float, data: np.ndarray, intr: Intrinsics, depth_scale_m: float
) -> DepthImage:
    """A Z16 frame's pixels (rows x columns uint16) and its intrinsics -> DepthImage."""
    depth = np.ascontiguousarray(data, dtype="<u2")
    if depth.shape != (intr.height, intr.width):
        raise ValueError(f"depth frame {depth.shape} != intrinsics {intr.height}x{intr.width}")
    return DepthImage(
        stamp=stamp,
        depth=depth.copy(),  # the frame's buffer is librealsense's, recycled after the call
        fx=float(intr.fx),
        fy=float(intr.fy),
        cx=float(intr.ppx),
        cy=float(intr.ppy),
        depth_scale_m=float(depth_scale_m),
    )


class Throttle:
    """Passes events at `rate_hz` on average out of a faster stream (deadline-based, so the
    mean rate holds even when the stream rate is not a multiple)."""

    def __init__(self, rate_hz: float) -> None:
        self.period_s = 1.0 / rate_hz
        self._due: float | None = None

    def due(self, now: float) -> bool:
        if self._due is not None and now < self._due:
            return False
        base = now if self._due is None else max(self._due, now - self.period_s)
        self._due = base + self.period_s
        return True


class DepthCamera:
    """A started RealSense pipeline with the configured filters."""

    def __init__(self, cfg: RobotConfig) -> None:
        self.rs = load_pyrealsense()
        rs, cam = self.rs, cfg.camera
        config = rs.config()
        config.enable_stream(
            rs.stream.depth, cam.width_px, cam.height_px, rs.format.z16, stream_rate_hz(cam.rate_hz)
        )
        self.pipeline = rs.pipeline()
        profile = self.pipeline.start(config)  # RuntimeError: No device connected
        self.depth_scale_m = profile.get_device().first_depth_sensor().get_depth_scale()
        self.filters = self._filters(cfg)

    def _filters(self, cfg: RobotConfig) -> list[Any]:
        rs, hw, cam = self.rs, cfg.hardware, cfg.camera
        out = []
        if hw.depth_decimation > 1:
            out.append(
                _with(rs.decimation_filter(), rs.option.filter_magnitude, hw.depth_decimation)
            )
        threshold = _with(rs.threshold_filter(), rs.option.min_distance, cam.min_range_m)
        out.append(_with(threshold, rs.option.max_distance, cam.max_range_m))
        smooth = []
        if hw.depth_spatial_filter:
            smooth.append(rs.spatial_filter())
        if hw.depth_temporal_filter:
            smooth.append(rs.temporal_filter())
        if smooth:  # both work in disparity space
            out += [rs.disparity_transform(True), *smooth, rs.disparity_transform(False)]
        if cam.fill_holes:
            out.append(rs.hole_filling_filter())
        return out

    def next_frame(self, timeout_s: float) -> Any:
        """The next filtered depth frame (RuntimeError on timeout). Every frame goes through
        the filters, also those not published: the temporal filter needs them all."""
        frame = self.pipeline.wait_for_frames(int(timeout_s * 1000)).get_depth_frame()
        for f in self.filters:
            frame = f.process(frame)
        return frame.as_depth_frame()

    def message(self, stamp: float, frame: Any) -> DepthImage:
        intr = frame.profile.as_video_stream_profile().get_intrinsics()
        return depth_image(stamp, np.asanyarray(frame.get_data()), intr, self.depth_scale_m)

    def close(self) -> None:
        self.pipeline.stop()


def _with(block: Any, option: Any, value: float) -> Any:
    """A processing block with one option set."""
    block.set_option(option, value)
    return block
