"""`hexapod report FILE.mcap [--out DIR]`: figures and summary metrics from a recording alone.

PNG figures (each titled, with axes and units), drawn when the log has their data. The
analogues of the paper's Figs. 9-14 (sec. 4; `hexapod.paperfigs`), with the legs the paper
names, each named from the recorded robot config's hip yaws ("front right"):

- `fig09_step_positions.png`: the robot from above in mid-run as legs 1, 3, 5 start a step,
  with their predicted footholds (control/footholds): this step's and the ones taken;
- `fig10_footholds.png`: the predicted footholds of legs 1, 3, 5 against the foot tip where
  each swing landed, joined pairwise (`hexapod.runlog.landings`, the same match and tip as
  the summary's `foothold_error_mm`; predicted only without truth/touchdown);
- `fig11_step7_even_legs.png`: legs 2, 4, 6 landing their 7th step, from above with their
  footholds and from the side over the terrain under each foot;
- `fig12_height_x_leg6.png`: leg 6 foot height against x, over the terrain under its track;
- `fig13_obstacles.png`: the robot from above when the most support feet stand 10 mm above
  the floor (the terrain under them, else the lowest foot of the run) while another stands on
  it, those legs and their heights named (skipped when no foot ever stands above it);
- `fig14_height_t_legs123.png`: foot heights of legs 1, 2, 3 against time.

Their feet are the ground truth (truth/state) where the log has it, else the planner's foot
targets placed with its body pose estimate (control/feet; a real robot's log), as each title
says. Their terrain is the recording's scenario (metadata), else there is none (footholds
only). A figure the log has no data for is skipped with one line on stderr saying why.
Further figures:

- `path.png`: the body path (truth/state, else the planner's estimate in control/feet) against
  the waypoints and ground track (guidance/mission, else the mission or the scenario), with
  the cross-track error (guidance/progress) below;
- `attitude.png`: body roll and pitch from the IMU (sensors/imu);
- `gait.png`: support and swing of each leg against time (control/feet swing flags).

`summary.json` holds `hexapod.metrics.summarize` of the log. FILE is the first file of a
recording set: the numbered files a restarted or rotating recorder added (`FILE.1.mcap`, ...)
are read with it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from hexapod import metrics, paperfigs
from hexapod.plot import BLACK, GREY, PALETTE, Figure, save_stacked
from hexapod.runlog import RunLog, read_log, run_config
from shared.config import RobotConfig
from shared.geometry import TRIPOD_A, TRIPOD_B
from shared.mcaplog import META_SCENARIO, LogError, Recording
from shared.scenario import ScenarioError, scenario_from_text


def ground_track(log: RunLog, start_xy: np.ndarray) -> np.ndarray | None:
    """The track guidance followed, start first: its own (guidance/mission), else the last
    mission's or the scenario's waypoints after `start_xy`."""
    tracks = log.get("guidance/mission")
    if tracks:
        return np.asarray(tracks[-1].waypoints)
    missions = log.get("mission")
    scenario = log.metadata.get(META_SCENARIO)
    if missions:
        wps = missions[-1].waypoints
    elif scenario:
        try:
            wps = scenario_from_text(scenario.get("yaml", ""), "the log's scenario").waypoints
        except ScenarioError as exc:
            print(f"hexapod report: {exc}; no scenario track", file=sys.stderr)
            wps = None
    else:
        wps = None
    if wps is None or not len(wps):
        return None
    return np.vstack([start_xy[:2], np.asarray(wps, dtype=float)])


def fig_path(log: RunLog) -> list[Figure]:
    states = log.get("truth/state")
    if states:
        xy, source = np.array([s.position[:2] for s in states]), "ground truth"
    elif log.get("control/feet"):
        xy, source = (
            np.array([f.body_pose[:2] for f in log.get("control/feet")]),
            "planner estimate",
        )
    else:
        return []
    track = ground_track(log, xy[0])
    title = f"Body path ({source})" + (
        " against the waypoints" if track is not None else ", no waypoints"
    )
    path = Figure(title, "world x (m)", "world y (m)", height=620, equal_aspect=True)
    if track is not None:
        path.line(track[:, 0], track[:, 1], GREY, "ground track", thickness=1)
        path.scatter(track[1:, 0], track[1:, 1], BLACK, "waypoints", size=6)
    path.line(xy[:, 0], xy[:, 1], PALETTE[0], "body path")
    path.scatter(xy[:1, 0], xy[:1, 1], PALETTE[2], "start", size=5)
    figures = [path]
    progress = log.get("guidance/progress")
    if progress and progress[-1].waypoints_total > 0:
        xte = Figure(
            "Cross-track error (guidance)", "time (s)", "cross-track error (mm)", height=360
        )
        xte.line(
            log.times("guidance/progress"),
            [1000 * p.cross_track_m for p in progress],
            PALETTE[3],
            "cross-track",
        )
        figures.append(xte)
    return figures


def fig_attitude(log: RunLog) -> Figure | None:
    imu = log.get("sensors/imu")
    if not imu:
        return None
    t = log.times("sensors/imu")
    fig = Figure("Body roll and pitch (IMU)", "time (s)", "angle (deg)", height=420)
    fig.line(t, np.degrees([m.roll for m in imu]), PALETTE[0], "roll")
    fig.line(t, np.degrees([m.pitch for m in imu]), PALETTE[1], "pitch")
    return fig


def support_intervals(t: np.ndarray, swing: np.ndarray) -> list[tuple[float, float]]:
    """[start, end) times of each support phase of one leg (swing flag False)."""
    support = ~swing
    edges = np.flatnonzero(np.diff(support.astype(int))) + 1
    out = []
    for part in np.split(np.arange(len(t)), edges):
        if part.size and support[part[0]]:
            end = t[part[-1] + 1] if part[-1] + 1 < len(t) else t[part[-1]]
            out.append((float(t[part[0]]), float(end)))
    return out


def fig_gait(log: RunLog) -> Figure | None:
    feet = log.get("control/feet")
    if not feet:
        return None
    t = log.times("control/feet")
    swing = np.array([f.swing for f in feet])
    ticks = [(7 - leg, f"leg {leg}") for leg in range(1, 7)]  # leg 1 on top
    title = "Gait diagram: support phases (bars), swing (gaps)"
    fig = Figure(title, "time (s)", "", height=380, yticks=ticks, legend_above=True)
    for leg in range(1, 7):
        row = 7 - leg
        tripod_a = leg in TRIPOD_A
        color = PALETTE[0] if tripod_a else BLACK
        for i, (a, b) in enumerate(support_intervals(t, swing[:, leg - 1])):
            first = i == 0 and leg in (TRIPOD_A[0], TRIPOD_B[0])
            label = f"tripod {'A' if tripod_a else 'B'}" if first else None
            fig.rect(a, b, row - 0.3, row + 0.3, color, label)
    return fig


def paper_figures(log: RunLog, cfg: RobotConfig) -> dict[str, Figure | list[Figure]]:
    """File name -> the panels of each of Figs. 9-14 the log has data for; each it has not is
    said on stderr, one line."""
    feet, terrain = paperfigs.feet_of(log), paperfigs.scenario_terrain(log)
    drawn = {
        "fig09_step_positions": paperfigs.fig9_step_positions(log, cfg, feet, terrain),
        "fig10_footholds": paperfigs.fig10_footholds(log, cfg),
        "fig11_step7_even_legs": paperfigs.fig11_even_step(log, cfg, feet, terrain),
        "fig12_height_x_leg6": paperfigs.fig12_height_x(cfg, feet, terrain),
        "fig13_obstacles": paperfigs.fig13_obstacles(cfg, feet, terrain),
        "fig14_height_t_legs123": paperfigs.fig14_height_t(cfg, feet),
    }
    for name, fig in drawn.items():
        if isinstance(fig, paperfigs.Skipped):
            print(f"hexapod report: {name}.png skipped: {fig.reason}", file=sys.stderr)
    return {k: v for k, v in drawn.items() if not isinstance(v, paperfigs.Skipped)}


def save(path: Path, fig: Figure | list[Figure]) -> Path:
    return save_stacked(path, *fig) if isinstance(fig, list) else fig.save(path)


def write_report(path: Path, out: Path) -> list[Path]:
    recording = Recording(path)
    log = read_log(recording)
    for note in recording.notes():
        print(f"hexapod report: {note}", file=sys.stderr)
    if not log.by_key:
        raise LogError(f"{path}: no messages to report on")
    cfg = run_config(log)
    out.mkdir(parents=True, exist_ok=True)
    written = [save(out / f"{name}.png", fig) for name, fig in paper_figures(log, cfg).items()]
    for name, fig in (("attitude", fig_attitude(log)), ("gait", fig_gait(log))):
        if fig is not None:
            written.append(fig.save(out / f"{name}.png"))
    path_figs = fig_path(log)
    if path_figs:
        written.append(save_stacked(out / "path.png", *path_figs))
    result = metrics.summarize_log(log, cfg)
    (out / "summary.json").write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
    written.append(out / "summary.json")
    return written


def cmd_report(args: argparse.Namespace) -> int:
    path = Path(args.file)
    out = Path(args.out) if args.out else path.with_name(f"{path.stem}-report")
    try:
        written = write_report(path, out)
    except LogError as exc:
        print(f"hexapod report: {exc}", file=sys.stderr)
        return 2
    for p in written:
        print(p)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="figures and summary metrics of a recording",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "file", help="the MCAP recording (its first file: FILE.1.mcap, ... are read with it)"
    )
    p.add_argument("--out", metavar="DIR", help="output directory (default: FILE-report/)")
    p.set_defaults(func=cmd_report)
