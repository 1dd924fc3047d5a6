"""RealSense wiring (a stand-in pyrealsense2): filters, stamps from the camera's clock, dropped
frames, a recording's playback; frame -> DepthImage, throttling, tick pacing."""

from __future__ import annotations

import collections
import dataclasses
import enum
import sys
import types
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from services.hw_gateway.clock import TickPacer
from services.hw_gateway.realsense import (
    DepthCamera,
    EndOfRecording,
    FrameGaps,
    StampMapper,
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
        DepthCamera(RobotConfig(), lambda _name, _n: None)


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


@pytest.mark.parametrize("epoch_s", [0.0, 1797581017.1653104, 1797580828.1743486])
def test_throttle_after_a_gap_passes_no_burst(epoch_s: float) -> None:
    """Frames 20-22 of a 30 Hz stream lost, thinned to 10 Hz: the frames after the gap pass
    at least half a period apart, at any epoch (the float sums differ)."""
    throttle = Throttle(10.0)
    frames = [n for n in range(60) if n not in (20, 21, 22)]
    passed = [n for n in frames if throttle.due(epoch_s + n / 30)]
    assert np.diff(passed).min() >= 2, passed


# --- DepthCamera against a stand-in pyrealsense2 ---------------------------------------------


class Domain(enum.Enum):
    """rs.timestamp_domain (pybind11 enums have `.name` too)."""

    hardware_clock = 0
    system_time = 1
    global_time = 2


class Clock:
    """The bus clock (s) for a camera under test: frames arrive, filters and sleeps take time."""

    def __init__(self, now: float) -> None:
        self.now, self.slept = now, []

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


class Block:
    def __init__(self, name: str, clock: Clock) -> None:
        self.name, self.options, self.clock = name, {}, clock

    def set_option(self, option: str, value: float) -> None:
        self.options[option] = value

    def process(self, frame: FakeFrame) -> FakeFrame:
        frame.trail.append(self.name)
        self.clock.now += 0.01  # 10 ms a filter: a stamp taken after them would show it
        return frame


class FakeFrame:
    """A depth frame: pixels, timestamp (ms) in a domain, frame number, arrival (bus s)."""

    def __init__(
        self,
        data: np.ndarray,
        timestamp_ms: float = 0.0,
        number: int = 0,
        domain: Domain = Domain.hardware_clock,
        arrival_s: float = 0.0,
    ) -> None:
        self.data, self.trail = data, []
        self.timestamp_ms, self.number, self.domain = timestamp_ms, number, domain
        self.arrival_s = arrival_s
        intr = intrinsics(data.shape[1], data.shape[0])
        self.profile = SimpleNamespace(
            as_video_stream_profile=lambda: SimpleNamespace(get_intrinsics=lambda: intr)
        )

    def get_timestamp(self) -> float:
        return self.timestamp_ms

    def get_frame_timestamp_domain(self) -> Domain:
        return self.domain

    def get_frame_number(self) -> int:
        return self.number

    def as_depth_frame(self) -> FakeFrame:
        return self

    def get_data(self) -> np.ndarray:
        return self.data


class FakeRs(types.ModuleType):
    """The part of pyrealsense2 the camera uses, recording how it is called: a pipeline that
    hands out `frames` in turn, each at its arrival time, then times out (a recording's
    playback reads `stopped` then)."""

    stream = SimpleNamespace(depth="depth")
    format = SimpleNamespace(z16="z16")
    option = SimpleNamespace(filter_magnitude="magnitude", min_distance="min", max_distance="max")
    playback_status = SimpleNamespace(playing="playing", stopped="stopped")

    def __init__(self, frames: list[FakeFrame], clock: Clock | None = None) -> None:
        super().__init__("pyrealsense2")
        self.frames, self.clock = list(frames), clock or Clock(0.0)
        self.blocks: list[Block] = []
        self.stream_args: tuple[Any, ...] = ()
        self.from_file: tuple[str, bool] | None = None
        self.real_time: bool | None = None
        self.started_real_time: bool | None = None
        self.timeout_ms = 0
        sensor = SimpleNamespace(get_depth_scale=lambda: 0.001)
        playback = SimpleNamespace(
            set_real_time=lambda on: setattr(self, "real_time", on),
            current_status=lambda: "playing" if self.frames else "stopped",
        )
        device = SimpleNamespace(first_depth_sensor=lambda: sensor, as_playback=lambda: playback)
        self.profile = SimpleNamespace(get_device=lambda: device)
        fake = self

        class Config:
            def enable_stream(self, *args: Any) -> None:
                fake.stream_args = args

            def enable_device_from_file(self, path: str, repeat_playback: bool = True) -> None:
                fake.from_file = (path, repeat_playback)

            def resolve(self, _pipeline: Any) -> Any:
                return fake.profile

        self.config = Config

    def pipeline(self) -> Any:
        return SimpleNamespace(start=self._start, wait_for_frames=self._wait)

    def _start(self, _config: Any) -> Any:
        self.started_real_time = self.real_time  # what the playback was set to when it started
        return self.profile

    def _wait(self, timeout_ms: int) -> Any:
        self.timeout_ms = timeout_ms
        if not self.frames:
            raise RuntimeError(f"Frame didn't arrive within {timeout_ms}")
        frame = self.frames.pop(0)
        self.clock.now = max(self.clock.now, frame.arrival_s)
        return SimpleNamespace(get_depth_frame=lambda: frame)

    def _block(self, name: str) -> Block:
        self.blocks.append(Block(name, self.clock))
        return self.blocks[-1]

    def decimation_filter(self) -> Block:
        return self._block("decimation")

    def threshold_filter(self) -> Block:
        return self._block("threshold")

    def spatial_filter(self) -> Block:
        return self._block("spatial")

    def temporal_filter(self) -> Block:
        return self._block("temporal")

    def disparity_transform(self, to_disparity: bool) -> Block:
        return self._block("to_disparity" if to_disparity else "to_depth")


def camera(
    monkeypatch: pytest.MonkeyPatch, rs: FakeRs, cfg: RobotConfig | None = None, **kw: Any
) -> tuple[DepthCamera, collections.Counter[str]]:
    """A DepthCamera on the stand-in, on its clock, and the counters it adds to."""
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    counts: collections.Counter[str] = collections.Counter()
    cam = DepthCamera(
        cfg or RobotConfig(),
        lambda name, n: counts.update({name: n}),
        clock=rs.clock,
        sleep=rs.clock.sleep,
        **kw,
    )
    return cam, counts


def test_camera_streams_z16_and_filters_in_order(monkeypatch: pytest.MonkeyPatch) -> None:
    data = dataclasses.asdict(RobotConfig())
    data["hardware"].update(
        depth_decimation=2, depth_spatial_filter=True, depth_temporal_filter=True
    )
    data["camera"]["fill_holes"] = True  # the height service's: not run here
    rs = FakeRs([FakeFrame(np.full((120, 212), 850, dtype=np.uint16))])
    cam, _ = camera(monkeypatch, rs, from_dict(data))
    assert rs.stream_args == ("depth", 424, 240, "z16", 15)  # 10 Hz is not offered: 15
    assert rs.from_file is None and rs.real_time is None
    frame = cam.next_frame(0.5)
    assert rs.timeout_ms == 500
    order = ["decimation", "threshold", "to_disparity", "spatial", "temporal", "to_depth"]
    assert frame.frame.trail == order
    assert rs.blocks[0].options == {"magnitude": 2}
    assert rs.blocks[1].options == {"min": 0.17, "max": 3.0}
    msg = cam.message(frame)
    assert msg.depth.shape == (120, 212) and msg.cx == 422.5 and msg.depth_scale_m == 0.001


def test_camera_default_filters_threshold_only(monkeypatch: pytest.MonkeyPatch) -> None:
    cam, _ = camera(monkeypatch, FakeRs([FakeFrame(np.zeros((240, 424), dtype=np.uint16))]))
    assert cam.next_frame(1.0).frame.trail == ["threshold"]


def frames(numbers: list[int], domain: Domain, t0_ms: float, at: float) -> list[FakeFrame]:
    """30 Hz frames numbered `numbers` from camera time t0_ms, each arriving 20 ms after it
    was taken, on a bus clock `at` s ahead of the camera's."""
    out = []
    for n in numbers:
        ms = t0_ms + n * 1000 / 30
        pixels = np.full((16, 24), n, dtype=np.uint16)
        out.append(FakeFrame(pixels, ms, n, domain, at + ms / 1000 + 0.020))
    return out


def test_live_frames_stamped_by_their_camera_time_and_gaps_counted(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    numbers = [100, 101, 102, 105, 106, 110]  # 2 + 3 dropped
    hw = frames(numbers, Domain.hardware_clock, 7e6, at=1000.0)
    hw[2].arrival_s += 0.015  # a slow USB transfer: the others set the offset
    rs = FakeRs(hw)
    cam, counts = camera(monkeypatch, rs, cfg=None)
    got = [cam.next_frame(1.0) for _ in numbers]
    # Mapped by the least delay seen so far: never after arrival, never the filters' time.
    arrivals = np.array([f.arrival_s for f in hw])
    stamps = np.array([f.stamp for f in got])
    taken = arrivals - 0.020
    taken[2] -= 0.015
    assert np.all(stamps <= arrivals) and np.all(stamps >= taken - 1e-9)
    assert np.allclose(stamps, taken + 0.020, atol=1e-5)  # late by the least delay, 20 ms
    assert cam.message(got[3]).stamp == got[3].stamp and cam.message(got[3]).depth[0, 0] == 105
    assert counts == {"camera_frames:hardware_clock": 6, "camera_dropped_frames": 5}


def test_live_global_time_is_taken_as_it_is(monkeypatch: pytest.MonkeyPatch) -> None:
    # Until librealsense has its fit the frames come in the hardware clock, then global time.
    first = frames([0, 1], Domain.hardware_clock, 9e6, at=1000.0)
    then = frames([2, 3], Domain.global_time, 0.0, at=0.0)
    wall = 1.7e9
    for f in then:
        f.timestamp_ms += wall * 1000  # global time: the host's clock, ms since the epoch
        f.arrival_s += wall
    then[1].timestamp_ms = (then[1].arrival_s + 0.005) * 1000  # ahead of its arrival: capped
    cam, counts = camera(monkeypatch, FakeRs(first + then))
    got = [cam.next_frame(1.0).stamp for _ in range(4)]
    assert got[2] == pytest.approx(then[0].timestamp_ms / 1000, abs=1e-6)
    assert got[3] == then[1].arrival_s
    assert counts == {"camera_frames:hardware_clock": 2, "camera_frames:global_time": 2}


def test_recording_plays_at_its_pace_not_in_real_time(monkeypatch: pytest.MonkeyPatch) -> None:
    # A recording's global time is the day it was recorded: mapped, not taken as it is.
    recorded = frames([0, 1, 2, 4, 5], Domain.global_time, 1.6e12, at=-1.6e9)
    for f in recorded:
        f.arrival_s = 0.0  # not in real time: each frame is there as soon as it is asked for
    rs = FakeRs(recorded, Clock(5000.0))
    cam, counts = camera(monkeypatch, rs, bag="/data/walk.db3")
    assert rs.from_file == ("/data/walk.db3", False) and rs.started_real_time is False
    assert rs.stream_args == ("depth",)  # the recorded stream, whatever its size
    got = [cam.next_frame(1.0) for _ in range(5)]
    stamps = np.array([f.stamp for f in got])
    recorded_s = np.array([f.timestamp_ms for f in recorded]) / 1000
    assert np.allclose(stamps - stamps[0], recorded_s - recorded_s[0], atol=1e-5)
    assert stamps[0] == 5000.0  # the first frame is due at once, on this bus's clock
    period = 1 / 30 - 0.01  # a frame period less the filter's 10 ms
    assert np.allclose(rs.clock.slept, [0, period, period, period + 1 / 30, period], atol=1e-5)
    assert counts == {"camera_frames:global_time": 5, "camera_dropped_frames": 1}
    with pytest.raises(EndOfRecording, match=r"recording /data/walk\.db3") as end:
        cam.next_frame(1.0)
    assert isinstance(end.value, OSError)  # the gateway marks the camera lost, at once


def test_recording_in_real_time_is_paced_by_librealsense(monkeypatch: pytest.MonkeyPatch) -> None:
    rs = FakeRs(frames([0, 1], Domain.hardware_clock, 0.0, at=50.0))
    cam, _ = camera(monkeypatch, rs, bag="walk.bag", real_time=True)
    assert rs.started_real_time is True
    for _ in range(2):
        cam.next_frame(1.0)
    assert rs.clock.slept == []
    rs.frames = []
    with pytest.raises(EndOfRecording):
        cam.next_frame(1.0)


def test_a_live_camera_that_times_out_raises_a_runtime_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    cam, _ = camera(monkeypatch, FakeRs([]))
    with pytest.raises(RuntimeError, match="didn't arrive") as err:
        cam.next_frame(1.0)
    assert not isinstance(err.value, EndOfRecording)  # the gateway retries a live camera


# --- camera time -> bus time, frame-number gaps ----------------------------------------------


def delays(rng: np.random.Generator, n: int) -> np.ndarray:
    """USB transfer delays (s): at least 8 ms, often a few ms more, sometimes 30 ms more."""
    return 0.008 + rng.exponential(0.003, n) + (rng.random(n) < 0.05) * 0.030


def mapped(mapper: StampMapper, camera_s: np.ndarray, arrival: np.ndarray) -> list[float]:
    return [mapper.stamp(c, "hardware_clock", a) for c, a in zip(camera_s, arrival, strict=True)]


@pytest.mark.parametrize("ppm", [-50.0, 0.0, 50.0])
def test_mapped_stamps_follow_a_drifting_camera_clock(ppm: float) -> None:
    """An hour at 30 Hz, the camera clock off the host's by `ppm`: each stamp is before its
    arrival and within a few ms of the frame's time plus the least delay (8 ms)."""
    rng = np.random.default_rng(1)
    taken = 1000.0 + np.arange(0, 3600, 1 / 30)  # host s
    camera_s = 77.0 + (taken - taken[0]) * (1 + ppm * 1e-6)
    arrival = taken + delays(rng, len(taken))
    stamps = np.array(mapped(StampMapper(live=True), camera_s, arrival))
    assert np.all(stamps <= arrival)
    error = stamps - (taken + 0.008)
    assert np.abs(error[30:]).max() < 0.002, np.abs(error[30:]).max()  # after the first second
    if ppm < 0:  # a plain running minimum (no rise) falls behind a slow camera clock
        late = mapped(StampMapper(live=True, drift_bound=0.0), camera_s, arrival)
        assert (taken[-1] + 0.008) - late[-1] > 0.15


def test_a_camera_clock_that_goes_back_starts_a_new_offset() -> None:
    mapper = StampMapper(live=True)
    wrap_s = 2**32 / 1e6  # the hardware clock's 32-bit microsecond counter
    before = [mapper.stamp(wrap_s - 0.1 + k / 30, "hardware_clock", 500 + k / 30) for k in (0, 1)]
    after = mapper.stamp(0.0, "hardware_clock", 500.1)
    assert before == pytest.approx([500.0, 500 + 1 / 30]) and after == pytest.approx(500.1)
    # A recording's frames, in the global time of the day it was made: mapped onto this bus.
    assert StampMapper(live=False).stamp(1.6e9, "global_time", 600.0) == 600.0


def test_dropped_frames_are_the_gaps_in_the_frame_numbers() -> None:
    gaps = FrameGaps()
    numbers = [10, 11, 14, 15, 15, 3, 4, 6]  # a repeat, then a restarted stream
    assert [gaps.dropped(n) for n in numbers] == [0, 0, 2, 0, 0, 0, 0, 1]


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
