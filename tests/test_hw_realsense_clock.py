"""RealSense wiring (a stand-in pyrealsense2), frame -> DepthImage, throttling, tick pacing."""

from __future__ import annotations

import dataclasses
import sys
import types
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from services.hw_gateway.clock import TickPacer
from services.hw_gateway.realsense import (
    DepthCamera,
    Throttle,
    depth_image,
    load_pyrealsense,
    stream_rate_hz,
)
from shared.config import RobotConfig, from_dict
from shared.messages import DepthImage, decode


def test_missing_package_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # makes the import fail
    with pytest.raises(RuntimeError, match=r"pyrealsense2.*--no-camera"):
        load_pyrealsense()
    with pytest.raises(RuntimeError, match="pyrealsense2"):
        DepthCamera(RobotConfig())


def intrinsics(w: int, h: int) -> SimpleNamespace:
    return SimpleNamespace(width=w, height=h, fx=427.1, fy=426.9, ppx=422.5, ppy=234.25)


def test_frame_data_to_depth_image_round_trip() -> None:
    data = np.arange(16 * 24, dtype=np.uint16).reshape(16, 24) * 100  # the smallest frame
    msg = depth_image(12.5, data, intrinsics(24, 16), 0.001)
    data[0, 0] = 9999  # the frame buffer is recycled: the message keeps its own copy
    back = decode(DepthImage, msg.encode())
    assert back.depth[0, 0] == 0 and back.depth[15, 23] == 38300 and back.depth.dtype == "<u2"
    assert (back.stamp, back.fx, back.fy, back.cx, back.cy) == (12.5, 427.1, 426.9, 422.5, 234.25)
    assert back.depth_scale_m == 0.001
    with pytest.raises(ValueError, match="intrinsics"):
        depth_image(0.0, data, intrinsics(16, 24), 0.001)


def test_stream_rate_is_the_lowest_offered_at_or_above() -> None:
    assert [stream_rate_hz(r) for r in (0.5, 6, 10, 15, 30, 45, 90)] == [6, 6, 15, 15, 30, 60, 90]


@pytest.mark.parametrize(("stream_hz", "rate_hz"), [(15, 10), (30, 10), (30, 30), (90, 7)])
def test_throttle_keeps_the_mean_rate(stream_hz: float, rate_hz: float) -> None:
    throttle = Throttle(rate_hz)
    passed = [t for t in np.arange(0, 20, 1 / stream_hz) if throttle.due(t)]
    assert abs(len(passed) - 20 * rate_hz) <= 1
    assert np.diff(passed).min() >= 1 / stream_hz - 1e-9


# --- DepthCamera against a stand-in pyrealsense2 ---------------------------------------------


class Block:
    def __init__(self, name: str) -> None:
        self.name, self.options = name, {}

    def set_option(self, option: str, value: float) -> None:
        self.options[option] = value

    def process(self, frame: FakeFrame) -> FakeFrame:
        frame.trail.append(self.name)
        return frame


class FakeFrame:
    def __init__(self, data: np.ndarray) -> None:
        self.data, self.trail = data, []
        intr = intrinsics(data.shape[1], data.shape[0])
        self.profile = SimpleNamespace(
            as_video_stream_profile=lambda: SimpleNamespace(get_intrinsics=lambda: intr)
        )

    def as_depth_frame(self) -> FakeFrame:
        return self

    def get_data(self) -> np.ndarray:
        return self.data


class FakeRs(types.ModuleType):
    """The part of pyrealsense2 the camera uses, recording how it is called."""

    stream = SimpleNamespace(depth="depth")
    format = SimpleNamespace(z16="z16")
    option = SimpleNamespace(filter_magnitude="magnitude", min_distance="min", max_distance="max")

    def __init__(self, data: np.ndarray) -> None:
        super().__init__("pyrealsense2")
        self.frame = FakeFrame(data)
        self.blocks: list[Block] = []
        self.stream_args: tuple[Any, ...] = ()
        self.timeout_ms = 0

    def config(self) -> Any:
        return SimpleNamespace(enable_stream=lambda *a: setattr(self, "stream_args", a))

    def pipeline(self) -> Any:
        sensor = SimpleNamespace(get_depth_scale=lambda: 0.001)
        device = SimpleNamespace(first_depth_sensor=lambda: sensor)
        return SimpleNamespace(
            start=lambda _config: SimpleNamespace(get_device=lambda: device),
            wait_for_frames=self._wait,
        )

    def _wait(self, timeout_ms: int) -> Any:
        self.timeout_ms = timeout_ms
        return SimpleNamespace(get_depth_frame=lambda: self.frame)

    def _block(self, name: str) -> Block:
        self.blocks.append(Block(name))
        return self.blocks[-1]

    def decimation_filter(self) -> Block:
        return self._block("decimation")

    def threshold_filter(self) -> Block:
        return self._block("threshold")

    def spatial_filter(self) -> Block:
        return self._block("spatial")

    def temporal_filter(self) -> Block:
        return self._block("temporal")

    def hole_filling_filter(self) -> Block:
        return self._block("hole_filling")

    def disparity_transform(self, to_disparity: bool) -> Block:
        return self._block("to_disparity" if to_disparity else "to_depth")


def test_camera_streams_z16_and_filters_in_order(monkeypatch: pytest.MonkeyPatch) -> None:
    data = dataclasses.asdict(RobotConfig())
    data["hardware"].update(
        depth_decimation=2, depth_spatial_filter=True, depth_temporal_filter=True
    )
    data["camera"]["fill_holes"] = True
    rs = FakeRs(np.full((120, 212), 850, dtype=np.uint16))
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    cam = DepthCamera(from_dict(data))
    assert rs.stream_args == ("depth", 424, 240, "z16", 15)  # 10 Hz is not offered: 15
    frame = cam.next_frame(0.5)
    assert rs.timeout_ms == 500
    order = ["decimation", "threshold", "to_disparity", "spatial", "temporal", "to_depth"]
    assert frame.trail == [*order, "hole_filling"]
    assert rs.blocks[0].options == {"magnitude": 2}
    assert rs.blocks[1].options == {"min": 0.17, "max": 3.0}
    msg = cam.message(3.0, frame)
    assert msg.depth.shape == (120, 212) and msg.cx == 422.5 and msg.depth_scale_m == 0.001


def test_camera_default_filters_threshold_only(monkeypatch: pytest.MonkeyPatch) -> None:
    rs = FakeRs(np.zeros((240, 424), dtype=np.uint16))
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    assert DepthCamera(RobotConfig()).next_frame(1.0).trail == ["threshold"]


# --- the tick pacer -----------------------------------------------------------------------


def test_pacer_ticks_on_deadlines_and_skips_missed_ones() -> None:
    p = TickPacer(0.02, start_s=100.0)
    assert p.wait_s(99.99) == pytest.approx(0.01)
    assert p.advance(100.0001) == 0 and p.tick == 0
    assert p.wait_s(100.005) == pytest.approx(0.015)
    assert p.advance(100.0203) == 0 and p.tick == 1
    assert p.wait_s(100.03) == pytest.approx(0.01)
    assert p.advance(100.0655) == 1 and p.tick == 3  # tick 2 missed: skipped, not bunched
    assert p.wait_s(100.0656) == pytest.approx(0.0144)
    assert p.advance(100.095) == 0 and p.tick == 4  # 15 ms late, within its period: taken
    assert p.wait_s(100.095) == pytest.approx(0.005)
