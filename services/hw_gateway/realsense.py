"""RealSense depth camera (live, or a recording: `.db3`, or a legacy `.bag`) -> DepthImage.

pyrealsense2 is imported only when the camera is opened, so the gateway runs without it
(`--no-camera`, or the camera reported missing); it is the `camera` extra (README.md, Camera).
The live pipeline streams Z16 at camera.width_px x camera.height_px; the D4xx offers only some
frame rates, so it streams at the lowest offered rate at or above camera.rate_hz and publishes
at camera.rate_hz. A recording plays the depth stream it holds, whatever its size and rate.

Filters here, in librealsense's recommended order, each with librealsense's own parameters:
decimation (hardware.depth_decimation, 1 = off), threshold to [camera.min_range_m,
camera.max_range_m] (always: closer or farther reads 0, as in the sim), spatial (magnitude 2,
alpha 0.5, delta 20, no hole filling) and temporal (alpha 0.4, delta 20, persistence 3) in
disparity space (hardware.depth_spatial_filter, hardware.depth_temporal_filter; both off by
default). Nothing else: camera.median_filter_px and camera.fill_holes are the height service's,
applied to every depth image, the sim's and the camera's alike. Intrinsics come from each output
frame's stream profile (decimation changes them), not from the config.

Stamps (`StampMapper`): each frame is stamped from its own timestamp (ms) and domain, read off
the raw frame on arrival, before any filter. Drops (`FrameGaps`): gaps in the frame numbers,
counted in `camera_dropped_frames`; `camera_frames:<domain>` counts the frames of each domain.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Protocol

import numpy as np

from shared.config import RobotConfig
from shared.messages import DepthImage

STREAM_RATES_HZ = (6, 15, 30, 60, 90)  # what the D4xx depth sensor offers
_NO_PACKAGE = (
    "the camera needs the pyrealsense2 package (pip install '.[camera]', or librealsense's "
    "Python bindings on a Jetson: services/hw_gateway/README.md); run with --no-camera to go "
    "without"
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
    mean rate holds even when the stream rate is not a multiple); after a gap it catches up by
    at most half a period, so no two events pass closer than that (an event on the deadline
    to the last bit, which the float sum of an epoch stamp decides, does not matter)."""

    def __init__(self, rate_hz: float) -> None:
        self.period_s = 1.0 / rate_hz
        self._due: float | None = None

    def due(self, now: float) -> bool:
        if self._due is not None and now < self._due:
            return False
        base = now if self._due is None else max(self._due, now - self.period_s / 2)
        self._due = base + self.period_s
        return True


# The most the camera's clock may run slow against the host's (s/s). Crystals are within
# ~50 ppm; a bound above that lets the offset follow a slow camera clock (`StampMapper`).
DRIFT_BOUND = 1e-4
_HOST_DOMAINS = ("global_time", "system_time")  # timestamps already on the host's clock


class StampMapper:
    """Camera timestamps -> bus time (on hardware the bus clock is the host's wall clock).

    A live camera's `global_time` (librealsense fits the camera clock onto the host's system
    clock, `global_time_enabled`, on by default) and `system_time` (the host's clock when the
    frame arrived: no metadata) are taken as they are, capped at the arrival time. Any other
    timestamp (`hardware_clock`: the camera's own microsecond counter, before global time has
    its fit, or without it; any frame of a recording, whose clock is the recording's) is mapped
    by an offset: the running minimum of arrival - camera time, let rise by DRIFT_BOUND per
    camera second, offset_k = min(offset_k-1 + DRIFT_BOUND (c_k - c_k-1), a_k - c_k). The frame
    with the least transport delay sets it, so a stamp is never after its arrival and is late
    by that least delay (a constant). A camera time going back (the 32-bit microsecond counter
    wraps every 71.6 min, a recording restarts) starts a new offset; one jumping ahead (from the
    hardware clock to a recording's global time) lowers it at once.
    """

    def __init__(self, live: bool, drift_bound: float = DRIFT_BOUND) -> None:
        self.live = live
        self.drift_bound = drift_bound
        self._last_s: float | None = None  # camera time of the last frame mapped
        self._offset_s = 0.0

    def stamp(self, camera_s: float, domain: str, arrival_s: float) -> float:
        """The bus time of a frame taken at `camera_s` (s, in `domain`) that arrived at
        `arrival_s` (s, bus time)."""
        if self.live and domain in _HOST_DOMAINS:
            self._last_s = None
            return min(camera_s, arrival_s)
        seen = arrival_s - camera_s
        last = self._last_s
        if last is None or camera_s < last:
            self._offset_s = seen
        else:
            self._offset_s = min(self._offset_s + self.drift_bound * (camera_s - last), seen)
        self._last_s = camera_s
        return min(camera_s + self._offset_s, arrival_s)  # the min: rounding, by an ulp


class FrameGaps:
    """Dropped frames from frame numbers: a frame number more than one past the last."""

    def __init__(self) -> None:
        self._last: int | None = None

    def dropped(self, number: int) -> int:
        """Frames missing before frame `number` (0 for the first, and when the numbers go back:
        a restarted stream or recording)."""
        last, self._last = self._last, number
        return 0 if last is None or number <= last else number - last - 1


class RecordingPace:
    """When a frame of a recording is due on the host clock. Played not in real time,
    librealsense hands out frames as fast as they are read and drops none; they are released
    at their recorded pace from the first one, as a live camera would deliver them."""

    def __init__(self) -> None:
        self._origin: tuple[float, float] | None = None  # (camera s, host s) of the first frame

    def wait_s(self, camera_s: float, now_s: float) -> float:
        """Seconds to wait before frame `camera_s` (s, camera time) is due (0: now or late)."""
        if self._origin is None or camera_s < self._origin[0]:  # first frame, or a restart
            self._origin = (camera_s, now_s)
        return max(0.0, self._origin[1] + (camera_s - self._origin[0]) - now_s)


class EndOfRecording(OSError):
    """The recording has no more frames: the gateway marks the camera lost with it, as it does a
    serial device that failed (an OSError), not after timeouts."""


@dataclass(frozen=True)
class DepthFrame:
    """A filtered depth frame and the bus time of the raw frame it came from. Make it a message
    and let it go: librealsense's frame pools hold only a few frames (a block fails past that)."""

    stamp: float
    frame: Any


class DepthCamera:
    """A started RealSense pipeline, live or playing `bag`, with the configured filters.

    `count(name, n)` takes the counters (the node's `counters.add`); `clock` is the bus clock
    (wall time on hardware) and `sleep` its wait, both replaceable for tests. A recording plays
    not in real time, paced by `RecordingPace`, unless `real_time` (librealsense paces it and
    drops the frames a slow reader misses: they show as `camera_dropped_frames`).
    """

    def __init__(
        self,
        cfg: RobotConfig,
        count: Callable[[str, int], None],
        bag: str = "",
        real_time: bool = False,
        clock: Callable[[], float] = time.time,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.rs = load_pyrealsense()
        self.count, self.bag, self.clock, self.sleep = count, bag, clock, sleep
        rs, cam = self.rs, cfg.camera
        config = rs.config()
        if bag:
            config.enable_device_from_file(bag, repeat_playback=False)
            config.enable_stream(rs.stream.depth)  # as recorded
        else:
            rate = stream_rate_hz(cam.rate_hz)
            config.enable_stream(rs.stream.depth, cam.width_px, cam.height_px, rs.format.z16, rate)
        self.pipeline = rs.pipeline()
        self.playback = None
        if bag:  # set before the start (which plays this same device), or its first frames
            # play in real time: all at once from a file recorded fast, most of them dropped.
            self.playback = config.resolve(self.pipeline).get_device().as_playback()
            self.playback.set_real_time(real_time)
        profile = self.pipeline.start(config)  # RuntimeError: No device connected
        device = profile.get_device()
        self.pace = RecordingPace() if bag and not real_time else None
        self.depth_scale_m = device.first_depth_sensor().get_depth_scale()
        self.filters = self._filters(cfg)
        self.stamps = StampMapper(live=not bag)
        self.gaps = FrameGaps()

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
        return out

    def next_frame(self, timeout_s: float) -> DepthFrame:
        """The next depth frame, stamped, then filtered (RuntimeError on timeout, EndOfRecording
        after a recording's last frame). Every frame goes through the filters, also those not
        published: the temporal filter needs them all."""
        raw = self._wait(timeout_s).get_depth_frame()
        camera_s = raw.get_timestamp() / 1000.0  # librealsense timestamps are in ms
        if self.pace is not None:
            self.sleep(self.pace.wait_s(camera_s, self.clock()))
        arrival_s = self.clock()
        domain = raw.get_frame_timestamp_domain().name
        self.count(f"camera_frames:{domain}", 1)
        dropped = self.gaps.dropped(raw.get_frame_number())
        if dropped:
            self.count("camera_dropped_frames", dropped)
        stamp = self.stamps.stamp(camera_s, domain, arrival_s)
        frame = raw
        for f in self.filters:
            frame = f.process(frame)
        return DepthFrame(stamp, frame.as_depth_frame())

    def _wait(self, timeout_s: float) -> Any:
        try:
            return self.pipeline.wait_for_frames(int(timeout_s * 1000))
        except RuntimeError:
            if self.playback is not None and self._ended():
                raise EndOfRecording(f"end of the recording {self.bag}") from None
            raise

    def _ended(self) -> bool:
        return self.playback.current_status() == self.rs.playback_status.stopped

    def message(self, frame: DepthFrame) -> DepthImage:
        intr = frame.frame.profile.as_video_stream_profile().get_intrinsics()
        data = np.asanyarray(frame.frame.get_data())
        return depth_image(frame.stamp, data, intr, self.depth_scale_m)

    def close(self) -> None:
        self.pipeline.stop()


def _with(block: Any, option: Any, value: float) -> Any:
    """A processing block with one option set."""
    block.set_option(option, value)
    return block
