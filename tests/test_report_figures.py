"""`hexapod report` on a synthetic walk, recorded with either robot layout (the rectangular
PhantomX and the paper's hexagon): which figures, what they are drawn from, the legs they name,
the plots."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from recorder_support import clock

from hexapod.paperfigs import Feet, Skipped, fig10_footholds, leg_name, obstacle_moment
from hexapod.plot import PALETTE, SHADE_DEPTH, Figure, nice_ticks, tick_label
from hexapod.report import ground_track, paper_figures, support_intervals, write_report
from hexapod.runlog import RunLog, landing_error_mm, landings, read_log, run_config
from services.recorder.core import Sample
from services.recorder.writer import McapFile
from shared import messages as m
from shared.config import RobotConfig, apply_overrides, as_dict, from_dict
from shared.geometry import TRIPOD_A, body_ik, neutral_feet
from shared.mcaplog import META_RUN_CONFIG, META_SCENARIO

TICKS, HALF = 200, 50  # 4 s at 50 Hz, a swing every 50 ticks
POSED = 3  # ticks the planner initialises (no pose estimate) for
WAYPOINTS = np.array([[0.2, 0.05], [0.5, 0.0]])
BOX_X0_M, BOX_TOP_M = 0.3, 0.03  # m: a box from this x on (the feet stand on its top)
FOOT_Z_M = 0.01  # m: the foot tip centre above the ground it stands on
# The two hip layouts, legs 1..6 (config/phantomx.yaml's and the paper's hexagon, leg 1 ahead,
# clockwise), and the names the paper's text gives them.
PHANTOMX = {
    "body.hip_x_m": [0.12, 0.0, -0.12, -0.12, 0.0, 0.12],
    "body.hip_y_m": [-0.06, -0.1, -0.06, 0.06, 0.1, 0.06],
    "body.hip_yaw_deg": [-45.0, -90.0, -135.0, 135.0, 90.0, 45.0],
}
HEXAGON = {
    "body.hip_x_m": [0.125, 0.0625, -0.0625, -0.125, -0.0625, 0.0625],
    "body.hip_y_m": [0.0, -0.10825, -0.10825, 0.0, 0.10825, 0.10825],
    "body.hip_yaw_deg": [0.0, -60.0, -120.0, 180.0, 120.0, 60.0],
}
NAMES = {
    "phantomx": ("front right", "middle right", "back right", "back left", "middle left",
                 "front left"),
    "hexagon": ("front", "front right", "back right", "back", "back left", "front left"),
}  # fmt: skip
LAYOUTS = {"phantomx": PHANTOMX, "hexagon": HEXAGON}
CFG = from_dict(apply_overrides(as_dict(RobotConfig()), PHANTOMX))
PAPER_FIGURES = {
    "fig09_step_positions.png",
    "fig10_footholds.png",
    "fig11_step7_even_legs.png",
    "fig12_height_x_leg6.png",
    "fig13_obstacles.png",
    "fig14_height_t_legs123.png",
}


def layout(name: str) -> RobotConfig:
    return from_dict(apply_overrides(as_dict(RobotConfig()), LAYOUTS[name]))


def metadata(cfg: RobotConfig, box: bool) -> dict[str, dict[str, str]]:
    """The recorder's run config; with `box`, a scenario of a box from BOX_X0_M on."""
    meta = {META_RUN_CONFIG: {"config_yaml": yaml.safe_dump(as_dict(cfg), sort_keys=False)}}
    if box:
        entry = {"type": "box", "center_m": [BOX_X0_M + 0.5, 0.0, BOX_TOP_M / 2],
                 "size_m": [1.0, 1.0, BOX_TOP_M]}  # fmt: skip
        command = {"t_s": 0.0, "speed_mps": 0.1}
        text = yaml.safe_dump(
            {"name": "box", "duration_s": 4, "terrain": [entry], "commands": [command]}
        )
        meta[META_SCENARIO] = {"name": "box", "yaml": text}
    return meta


def put(f: McapFile, suffix: str, msg: m.Message, tick: int) -> None:
    enc = f"application/msgpack;{msg.NAME}"
    f.write(Sample(f"hexapod/r/{suffix}", enc, msg.encode(), 10**18 + tick * 20_000_000))


def walk(
    path: Path, truth: bool, cfg: RobotConfig = CFG, box: bool = False, scenario: bool = True
) -> None:
    """A tripod walk along +x at 0.1 m/s: tripod A swings first, a swing lasts 50 ticks; with
    `box`, the feet stand on a box from BOX_X0_M on (in the log's scenario with `scenario`)."""
    f = McapFile(path, metadata(cfg, box and scenario))
    stance, _ = body_ik(cfg, neutral_feet(cfg))  # measured joints: the tips stand at neutral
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
        ground = np.where(box & (feet_world[:, 0] > BOX_X0_M), BOX_TOP_M, 0.0)
        feet_world[:, 2] = ground + FOOT_Z_M + np.where(swing, apex * np.sin(np.pi * phase), 0)
        put(f, "sensors/imu", m.Imu(stamp=t, roll=0.01 * np.sin(t), pitch=0.02, yaw=0.0,
                                    gyro=np.zeros(3), accel=np.zeros(3)), k)  # fmt: skip
        posed = k >= POSED  # before, no pose: the planner's targets hang below the origin
        put(f, "control/feet", m.FootTargets(
            stamp=t, tick=k, feet=feet_world - body, swing=swing,
            body_pose=np.array([*body, 0.0]) * posed, phase=phase, step_frequency_hz=0.5,
            step_index=k // HALF, state="walking" if posed else "initialising",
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
                stamp=t, position=stance, velocity=rest, effort=rest), k)  # fmt: skip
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


@pytest.mark.parametrize("robot", sorted(LAYOUTS))
def test_report_with_truth(tmp_path: Path, robot: str) -> None:
    log = tmp_path / "walk.mcap"
    walk(log, truth=True, cfg=layout(robot), box=True)
    written = {p.name for p in write_report(log, tmp_path / "out")}
    assert written == PAPER_FIGURES | {"path.png", "attitude.png", "gait.png", "summary.json"}
    out = tmp_path / "out"
    assert cv2.imread(str(out / "path.png")).shape == (620 + 360, 900, 3)  # path over cross-track
    assert cv2.imread(str(out / "fig11_step7_even_legs.png")).shape == (620 + 420, 900, 3)
    for name, leg in (("fig09", 1), ("fig10", 1), ("fig11", 2), ("fig12", 6), ("fig14", 1)):
        png = next(out.glob(f"{name}_*.png"))
        assert colour_pixels(png, PALETTE[leg - 1]) > 100, name  # data drawn, not a blank frame
    top_grey = 255 - SHADE_DEPTH  # the box's top, the terrain's highest
    assert colour_pixels(out / "fig13_obstacles.png", (top_grey,) * 3) > 1000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ticks"] == TICKS


@pytest.mark.parametrize("robot", sorted(LAYOUTS))
def test_leg_names_from_the_hip_yaws(robot: str) -> None:
    cfg = layout(robot)
    assert tuple(leg_name(cfg, leg) for leg in range(1, 7)) == NAMES[robot]


@pytest.mark.parametrize("robot", sorted(LAYOUTS))
def test_titles_name_the_papers_legs(tmp_path: Path, robot: str) -> None:
    """Each figure's legs, named from the recorded config; Fig. 13's are the support feet on
    the box when the most stand on it while another stands on the floor (legs 1 and 3 as
    tripod A lands, 3 s in; from 3.6 s on leg 5 is up too, none on the floor)."""
    path = tmp_path / "walk.mcap"
    walk(path, truth=True, cfg=layout(robot), box=True)
    log = read_log(path)
    assert run_config(log) == layout(robot)
    figs = paper_figures(log, run_config(log))
    named = {leg: f"{leg} ({NAMES[robot][leg - 1]})" for leg in range(1, 7)}
    title = {name: (f[0] if isinstance(f, list) else f).title for name, f in figs.items()}
    assert title["fig09_step_positions"].startswith(
        f"Fig. 9 analogue: steps of legs {named[1]}, {named[3]}, {named[5]}, t = "
    )
    assert f"legs {named[1]}, {named[3]}, {named[5]}" in title["fig10_footholds"]
    assert (
        f"legs {named[2]}, {named[4]}, {named[6]} land at their step 2 (the log has 2)"
        in (title["fig11_step7_even_legs"])
    )
    assert f"leg {named[6]} against x (ground truth)" in title["fig12_height_x_leg6"]
    assert title["fig13_obstacles"].startswith(
        f"Fig. 13 analogue: legs {named[1]}, {named[3]} on the obstacles, t = 3.0 s"
    )
    assert (
        f"legs {named[1]}, {named[2]}, {named[3]} (ground truth)"
        in (title["fig14_height_t_legs123"])
    )


def test_footholds_figure_matches_as_the_summary(tmp_path: Path) -> None:
    """Each prediction of legs 1, 3, 5 joined to its swing's landing (not the scuff at
    lift-off), at the FK tip of the measured joints (not truth/touchdown's sphere centre,
    20 mm short here)."""
    path = tmp_path / "walk.mcap"
    walk(path, truth=True)
    log = read_log(path)
    landed, _ = landings(log, CFG)
    # the last step lands on the last tick: no control/feet after it says it was swung
    assert len(landed) == 3 * (TICKS // HALF - 1)
    assert all(round(x.touchdown.stamp / 0.02) % HALF == HALF - 1 for x in landed)
    odd = [landing_error_mm(x) for x in landed if x.leg in TRIPOD_A]
    assert len(odd) == 3 * (TICKS // HALF) // 2
    assert abs(np.mean(odd) - 20.0) > 5.0  # the tips are not where the sphere centres are
    fig = fig10_footholds(log, CFG)
    assert not isinstance(fig, Skipped) and fig.title.endswith(f"mean error {np.mean(odd):.0f} mm")


def test_report_without_truth_uses_the_planners_targets(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A real robot's log: the feet are the planner's targets once it has a pose, the
    footholds predicted only, and Fig. 13 is skipped on a flat floor (no scenario, no foot
    ever above the others), one line saying why."""
    log = tmp_path / "robot.mcap"
    walk(log, truth=False)
    capsys.readouterr()
    written = {p.name for p in write_report(log, tmp_path / "out")}
    assert written == PAPER_FIGURES - {"fig13_obstacles.png"} | {
        "path.png", "attitude.png", "gait.png", "summary.json"
    }  # fmt: skip
    assert capsys.readouterr().err.splitlines() == [
        "hexapod report: fig13_obstacles.png skipped: no support foot ever stood 10 mm above "
        "the floor"
    ]


def test_obstacles_of_a_log_without_terrain(tmp_path: Path) -> None:
    """No scenario, no truth: the feet above the lowest one stand on something."""
    path = tmp_path / "robot.mcap"
    walk(path, truth=False, box=True, scenario=False)
    fig = paper_figures(read_log(path), CFG)["fig13_obstacles"]
    assert not isinstance(fig, list)
    assert fig.title.startswith("Fig. 13 analogue: legs 1 (front right), 3 (back right) on ")
    assert fig.title.endswith("t = 3.0 s, no terrain in the log")


def test_obstacles_are_where_the_robot_straddles_them() -> None:
    """Fig. 13's moment: 3 feet up while 3 stand on the floor beats 6 up on a platform, and
    4 up beats 3; on a platform only, the platform; swinging feet do not count."""
    z = np.array([[0.05] * 6, [0.05] * 3 + [0.0] * 3, [0.05] * 4 + [0.0] * 2, [0.05] * 6])
    support = np.ones((4, 6), bool)
    support[3] = False  # all up but in swing: never counts
    feet = Feet(np.arange(4.0), np.dstack([np.zeros((4, 6, 2)), z]), support,
                np.zeros((4, 3)), np.zeros(4), "ground truth")  # fmt: skip
    k, legs = obstacle_moment(feet, None)
    assert k == 2 and legs.tolist() == [1, 2, 3, 4]
    # on the platform, then every foot swinging at floor level (the run's lowest)
    on = np.dstack([np.zeros((2, 6, 2)), [[0.05] * 6, [0.0] * 6]])
    platform = Feet(feet.t[:2], on, support[[0, 3]], feet.body[:2], feet.yaw[:2], "x")
    k, legs = obstacle_moment(platform, None)
    assert k == 0 and legs.tolist() == [1, 2, 3, 4, 5, 6]


def test_report_of_a_log_without_steps_says_what_it_skipped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "imu.mcap"
    f = McapFile(path, {})
    for k in range(10):
        put(f, "clock", clock(k), k)
        put(f, "sensors/imu", m.Imu(stamp=0.02 * k, roll=0.0, pitch=0.0, yaw=0.0,
                                    gyro=np.zeros(3), accel=np.zeros(3)), k)  # fmt: skip
    f.close()
    capsys.readouterr()
    written = {p.name for p in write_report(path, tmp_path / "out")}
    assert written == {"attitude.png", "summary.json"}
    skipped = capsys.readouterr().err.splitlines()
    assert [line.split(".png")[0] for line in skipped] == [
        f"hexapod report: {name.removesuffix('.png')}" for name in sorted(PAPER_FIGURES)
    ]


def test_support_intervals() -> None:
    t = np.arange(8) * 0.5
    swing = np.array([1, 1, 0, 0, 0, 1, 0, 0], bool)
    assert support_intervals(t, swing) == [(1.0, 2.5), (3.0, 3.5)]


def test_ticks() -> None:
    np.testing.assert_allclose(nice_ticks(0.0, 1.0), [0, 0.2, 0.4, 0.6, 0.8, 1.0])
    np.testing.assert_allclose(nice_ticks(-13, 41), [-10, 0, 10, 20, 30, 40])
    assert tick_label(0.25, 0.25) == "0.25" and tick_label(-1e-17, 0.2) == "0.0"
    assert tick_label(20.0, 10.0) == "20"
    assert tick_label(75.0, 25.0) == "75" and tick_label(7.5, 2.5) == "7.5"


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
