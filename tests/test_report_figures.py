"""`hexapod report` on a synthetic walk: which figures, what they are drawn from, the plots."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from recorder_support import clock

from hexapod.plot import PALETTE, Figure, nice_ticks, tick_label
from hexapod.report import fig_footholds, ground_track, support_intervals, write_report
from hexapod.runlog import RunLog, landing_error_mm, landings, read_log
from services.recorder.core import Sample
from services.recorder.writer import McapFile
from shared import messages as m
from shared.config import RobotConfig
from shared.geometry import TRIPOD_A, body_ik, neutral_feet

TICKS, HALF = 200, 50  # 4 s at 50 Hz, a swing every 50 ticks
WAYPOINTS = np.array([[0.2, 0.05], [0.5, 0.0]])
CFG = RobotConfig()
STANCE, _ = body_ik(CFG, neutral_feet(CFG))  # measured joints: the tips stand at neutral


def put(f: McapFile, suffix: str, msg: m.Message, tick: int) -> None:
    enc = f"application/msgpack;{msg.NAME}"
    f.write(Sample(f"hexapod/r/{suffix}", enc, msg.encode(), 10**18 + tick * 20_000_000))


def walk(path: Path, truth: bool) -> None:
    """A tripod walk along +x at 0.1 m/s: tripod A swings first, a swing lasts 50 ticks."""
    f = McapFile(path, {})
    put(f, "mission", m.Mission(stamp=0.0, waypoints=WAYPOINTS), 0)
    planned: dict[int, np.ndarray] = {}  # leg -> predicted foothold of its current swing
    for k in range(TICKS):
        t = k * 0.02
        put(f, "clock", clock(k), k)
        a_swings = (k // HALF) % 2 == 0
        swing = np.array([(leg in TRIPOD_A) == a_swings for leg in range(1, 7)])
        phase = (k % HALF) / HALF
        body = np.array([0.1 * t, 0.01 * np.sin(t), 0.1])
        feet_world = np.zeros((6, 3))
        feet_world[:, 0] = body[0] + np.linspace(0.1, -0.1, 6)
        apex = 0.04 + 0.003 * np.arange(6)  # legs differ, so none hides another
        feet_world[:, 2] = 0.01 + np.where(swing, apex * np.sin(np.pi * phase), 0.0)
        put(f, "sensors/imu", m.Imu(stamp=t, roll=0.01 * np.sin(t), pitch=0.02, yaw=0.0,
                                    gyro=np.zeros(3), accel=np.zeros(3)), k)  # fmt: skip
        put(f, "control/feet", m.FootTargets(
            stamp=t, tick=k, feet=feet_world - body, swing=swing,
            body_pose=np.array([*body, 0.0]), phase=phase, step_frequency_hz=0.5,
            step_index=k // HALF, state="walking",
            footing=np.zeros(6, np.uint8)), k)  # fmt: skip
        put(f, "guidance/progress", m.GuidanceProgress(
            stamp=t, leg_index=0, waypoints_total=2, waypoints_reached=0,
            cross_track_m=0.01 * np.sin(t), in_track_m=0.1 * t, done=False,
            state="tracking"), k)  # fmt: skip
        if k % HALF == 0:
            legs = np.array([leg for leg in range(1, 7) if swing[leg - 1]])
            target = feet_world[legs - 1, :2] + [0.05, 0.0]
            planned.update(zip(legs.tolist(), target, strict=True))
            put(f, "control/footholds", m.Footholds(
                stamp=t, step_index=k // HALF, legs=legs, world_xy=target,
                support_legs=np.array([leg for leg in range(1, 7) if not swing[leg - 1]]),
                support_world=np.zeros((3, 3)), support_body=np.zeros((3, 3)),
                body_pose=np.array([*body, 0.0])), k)  # fmt: skip
        if truth:
            rest = np.zeros(18)
            put(f, "sensors/joints", m.JointState(
                stamp=t, position=STANCE, velocity=rest, effort=rest), k)  # fmt: skip
            put(f, "truth/state", m.TruthState(
                stamp=t, tick=k, position=body, rpy=np.zeros(3), feet=feet_world,
                contact=~swing, force=np.zeros(6), body_ground_contact=False), k)  # fmt: skip
            if k % HALF == 2:  # a scuff just after lift-off, at the old place
                for leg in np.flatnonzero(swing) + 1:
                    put(f, "truth/touchdown", m.TruthTouchdown(
                        stamp=t, leg=int(leg), position=feet_world[leg - 1] - [0.1, 0, 0],
                        terrain_height=0.0), k)  # fmt: skip
            if k % HALF == HALF - 1:  # the landing, 2 cm short of the prediction
                for leg in np.flatnonzero(swing) + 1:
                    landed = np.array([*(planned[leg] - [0.02, 0.0]), 0.01])
                    put(f, "truth/touchdown", m.TruthTouchdown(
                        stamp=t, leg=int(leg), position=landed, terrain_height=0.0), k)  # fmt: skip
    f.close()


def colour_pixels(png: Path, bgr: tuple[int, int, int]) -> int:
    img = cv2.imread(str(png))
    return int(np.count_nonzero(np.all(np.abs(img.astype(int) - bgr) <= 10, axis=-1)))


def test_report_with_truth(tmp_path: Path) -> None:
    log = tmp_path / "walk.mcap"
    walk(log, truth=True)
    written = {p.name for p in write_report(log, tmp_path / "out")}
    assert written == {
        "footholds.png",
        "foot_height_x_leg6.png",
        "foot_height_t_legs123.png",
        "path.png",
        "attitude.png",
        "gait.png",
        "summary.json",
    }
    out = tmp_path / "out"
    assert cv2.imread(str(out / "path.png")).shape == (620 + 360, 900, 3)  # path over cross-track
    for name in written - {"summary.json", "foot_height_x_leg6.png"}:
        assert colour_pixels(out / name, PALETTE[0]) > 100, name  # data drawn, not a blank frame
    assert colour_pixels(out / "foot_height_x_leg6.png", PALETTE[5]) > 200  # leg 6's colour
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ticks"] == TICKS


def test_footholds_figure_matches_as_the_summary(tmp_path: Path) -> None:
    """Each prediction joined to its swing's landing (not the scuff at lift-off), at the FK
    tip of the measured joints (not truth/touchdown's sphere centre, 20 mm short here)."""
    path = tmp_path / "walk.mcap"
    walk(path, truth=True)
    log = read_log(path)
    landed, _ = landings(log, CFG)
    assert len(landed) == 3 * (TICKS // HALF)
    assert all(round(x.touchdown.stamp / 0.02) % HALF == HALF - 1 for x in landed)
    mean_mm = np.mean([landing_error_mm(x) for x in landed])
    assert abs(mean_mm - 20.0) > 5.0  # the tips are not where the sphere centres are
    fig = fig_footholds(log, CFG)
    assert fig is not None and fig.title.endswith(f"mean error {mean_mm:.0f} mm")


def test_report_without_truth_uses_the_estimate(tmp_path: Path) -> None:
    log = tmp_path / "robot.mcap"
    walk(log, truth=False)
    written = {p.name for p in write_report(log, tmp_path / "out")}
    assert "foot_height_x_leg6.png" not in written and "foot_height_t_legs123.png" not in written
    assert {"path.png", "attitude.png", "gait.png", "footholds.png"} <= written


def test_support_intervals() -> None:
    t = np.arange(8) * 0.5
    swing = np.array([1, 1, 0, 0, 0, 1, 0, 0], bool)
    assert support_intervals(t, swing) == [(1.0, 2.5), (3.0, 3.5)]


def test_ticks() -> None:
    np.testing.assert_allclose(nice_ticks(0.0, 1.0), [0, 0.2, 0.4, 0.6, 0.8, 1.0])
    np.testing.assert_allclose(nice_ticks(-13, 41), [-10, 0, 10, 20, 30, 40])
    assert tick_label(0.25, 0.25) == "0.25" and tick_label(-1e-17, 0.2) == "0.0"
    assert tick_label(20.0, 10.0) == "20"


@pytest.mark.parametrize("corner", ["top-right", "bottom-left"])
def test_legend_avoids_the_data(tmp_path: Path, corner: str) -> None:
    """Data crowded in one corner: the legend goes to another, and the data stay visible."""
    fig = Figure("t", "x (m)", "y (m)")
    x = np.linspace(0, 1, 50)
    fig.line(x, x, (0, 0, 0))
    crowd = (0.9, 1.0) if corner == "top-right" else (0.0, 0.1)
    xs, ys = np.meshgrid(np.linspace(*crowd, 10), np.linspace(*crowd, 10))
    fig.scatter(xs.ravel(), ys.ravel(), (0, 0, 255), "crowd")
    img = fig.render()
    red = np.all(img == (0, 0, 255), axis=-1)
    h, w = red.shape
    quadrant = red[: h // 2, w // 2 :] if corner == "top-right" else red[h // 2 :, : w // 2]
    assert quadrant.sum() > 0.9 * red.sum()  # nothing drawn over the crowd


def test_ground_track_prefers_the_one_guidance_followed() -> None:
    start = np.array([0.1, 0.2])
    mission = m.Mission(stamp=0.0, waypoints=WAYPOINTS)
    followed = m.Mission(stamp=1.0, waypoints=np.array([[0.0, 0.0], *WAYPOINTS]))
    log = RunLog(by_key={"mission": [mission]})
    np.testing.assert_allclose(ground_track(log, start), [start, *WAYPOINTS])
    log.by_key["guidance/mission"] = [followed]
    np.testing.assert_allclose(ground_track(log, start), followed.waypoints)
    scenario = {"scenario": {"name": "s", "yaml": "name: s\nduration_s: 1\nwaypoints: [[1, 2]]"}}
    np.testing.assert_allclose(ground_track(RunLog(metadata=scenario), start), [start, [1, 2]])
    assert ground_track(RunLog(), start) is None
