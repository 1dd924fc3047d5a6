"""The analogues of the paper's Figs. 9-14 (sec. 4), drawn from a run log with the legs the
paper names, each leg named by its hip yaw in the recorded robot config (`leg_name`).

The paper drew its feet from FK of the joints and the body pose. Here the feet are the ground
truth (truth/state) where the log has it, else the planner's targets (control/feet, with its
body pose estimate): a real robot's log gets every figure it has data for, and each function
returns a `Skipped` with the reason for one it has none for. The terrain is the recording's
scenario (its metadata), built as the sim builds it; a log without one gets footholds only.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from hexapod.plot import BLACK, GREY, PALETTE, Figure
from hexapod.runlog import RunLog, landing_error_mm, landings
from services.planner.planner import PlannerState
from services.sim.terrain import Terrain, TerrainError, build_terrain, terrain_height
from shared.config import RobotConfig
from shared.geometry import hip_positions, hip_yaws, rot_z
from shared.mcaplog import META_SCENARIO
from shared.scenario import ScenarioError, scenario_from_text

FIG10_LEGS = (1, 3, 5)  # the odd legs of Figs. 9-10
FIG11_LEGS = (2, 4, 6)  # the even legs of Fig. 11 ...
FIG11_STEP = 7  # ... at their 7th step
FIG12_LEG = 6
FIG14_LEGS = (1, 2, 3)
ON_OBSTACLE_M = 0.01  # m: a support foot this far above the floor stands on something (Fig. 13)
SHADE_CELL_M = 0.005  # m: terrain sampling of the top views
SHADE_MARGIN_M = 0.3  # m: terrain drawn this far beyond the data, for the panel's padding
PROFILE_STEP_M = 0.002  # m: terrain sampling of the side views


Planned = dict[int, list[tuple[float, np.ndarray]]]  # leg -> (s, world xy (m)) of its footholds


@dataclass(frozen=True)
class Skipped:
    """A figure the log has no data for, and why."""

    reason: str


def leg_name(cfg: RobotConfig, leg: int) -> str:
    """Where the leg sits ("front", "front right", "middle left", ...), from its hip yaw
    (counter-clockwise from body +x, so negative is right) in 45 deg sectors."""
    yaw = (math.degrees(float(hip_yaws(cfg)[leg - 1])) + 180.0) % 360.0 - 180.0
    fore = "front" if abs(yaw) < 67.5 else "middle" if abs(yaw) <= 112.5 else "back"
    if abs(yaw) < 22.5 or abs(yaw) > 157.5:
        return fore
    return f"{fore} {'right' if yaw < 0 else 'left'}"


def legs_named(cfg: RobotConfig, legs: tuple[int, ...] | list[int]) -> str:
    return ", ".join(f"{leg} ({leg_name(cfg, leg)})" for leg in legs)


@dataclass(frozen=True)
class Feet:
    """World foot positions and body pose over time, from the best source the log has."""

    t: np.ndarray  # (n,) s since the log's t0
    feet: np.ndarray  # (n, 6, 3) m, world
    support: np.ndarray  # (n, 6) bool, foot on the ground (truth) or in support (planner)
    body: np.ndarray  # (n, 3) m, world body origin
    yaw: np.ndarray  # (n,) rad
    source: str

    @property
    def z_label(self) -> str:
        """What the heights are: the sphere's centre (truth) or the tip target (planner)."""
        what = "foot tip centre" if self.source == "ground truth" else "foot target"
        return f"{what} z (mm)"

    def index(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.t, t), 0, len(self.t) - 1))

    def landed(self, k: int, legs: tuple[int, ...]) -> int:
        """The first sample after `k` at which the feet of `legs` all stand again, once one
        of them has lifted; the last sample if they never do."""
        down = self.support[k:, np.array(legs) - 1].all(axis=1)
        lifted = np.flatnonzero(~down)
        if lifted.size:
            again = np.flatnonzero(down[lifted[0] :])
            if again.size:
                return k + int(lifted[0] + again[0])
        return len(self.t) - 1


def feet_of(log: RunLog) -> Feet | None:
    """The true foot tip centres (truth/state), else the planner's foot targets in the world
    (control/feet: body-frame targets placed with its body pose estimate, once it has one),
    else None."""
    states = log.get("truth/state")
    if states:
        return Feet(
            log.times("truth/state"),
            np.array([s.feet for s in states]),
            np.array([s.contact for s in states]),
            np.array([s.position for s in states]),
            np.array([s.rpy[2] for s in states]),
            "ground truth",
        )
    posed = [(t, f) for t, f in zip(log.times("control/feet"), log.get("control/feet"), strict=True)
             if f.state != PlannerState.INITIALISING.value]  # fmt: skip
    if not posed:
        return None
    times, targets = np.array([t for t, _ in posed]), [f for _, f in posed]
    pose = np.array([f.body_pose for f in targets])
    body = np.array([f.feet for f in targets]) @ np.transpose(rot_z(pose[:, 3]), (0, 2, 1))
    return Feet(
        times,
        body + pose[:, None, :3],
        ~np.array([f.swing for f in targets]),
        pose[:, :3],
        pose[:, 3],
        "planner's targets",
    )


def scenario_terrain(log: RunLog) -> Terrain | None:
    """The terrain of the recording's scenario (the sim's primitives), None without one."""
    scenario = log.metadata.get(META_SCENARIO)
    if not scenario:
        return None
    try:
        entries = scenario_from_text(scenario.get("yaml", ""), "the log's scenario").terrain
        return build_terrain(entries)
    except (ScenarioError, TerrainError) as exc:
        print(f"hexapod report: {exc}; no terrain in the figures", file=sys.stderr)
        return None


def draw_terrain(fig: Figure, terrain: Terrain | None, xy: np.ndarray) -> None:
    """Shade the terrain's height under a top view around the points `xy` (n, 2)."""
    if terrain is None:
        return
    lo, hi = xy.min(axis=0) - SHADE_MARGIN_M, xy.max(axis=0) + SHADE_MARGIN_M
    gx, gy = (np.arange(a, b, SHADE_CELL_M) for a, b in zip(lo, hi, strict=True))
    h = terrain_height(terrain, gx[None, :], gy[:, None])
    if h.max() > 0:
        fig.shade(gx, gy, h, f"terrain, darker higher (top {1000 * h.max():.0f} mm)")


def draw_robot_top(
    fig: Figure,
    cfg: RobotConfig,
    feet: Feet,
    k: int,
    legs: tuple[int, ...],
    notes: dict[int, str] | None = None,
) -> None:
    """The body (its hip polygon) and the legs (hip to foot) at sample `k`, seen from above;
    the feet of `legs` in their colours, named (and `notes` added to their legend)."""
    hips = hip_positions(cfg)[:, :2] @ rot_z(feet.yaw[k])[:2, :2].T + feet.body[k, :2]
    ring = np.vstack([hips, hips[:1]])
    fig.line(ring[:, 0], ring[:, 1], BLACK, "body (hips)", thickness=2)
    fig.segments(hips, feet.feet[k, :, :2], BLACK)
    for leg in legs:
        tip = feet.feet[k, leg - 1]
        label = f"leg {leg} {leg_name(cfg, leg)}{(notes or {}).get(leg, '')}"
        fig.scatter(tip[:1], tip[1:2], PALETTE[leg - 1], label, size=6)


def draw_planned(fig: Figure, planned: Planned, label: str) -> None:
    """Predicted footholds from above: the earlier ones (o) and the last of each leg (+)."""
    for leg, plans in planned.items():
        if plans:
            xy = np.array([p for _, p in plans])
            fig.scatter(xy[:-1, 0], xy[:-1, 1], PALETTE[leg - 1], size=3)
            fig.scatter(xy[-1:, 0], xy[-1:, 1], PALETTE[leg - 1], label, size=7, cross=True)
            label = None


def view_points(feet: Feet, k: int, planned: Planned) -> np.ndarray:
    """(n, 2) world xy a top view at sample `k` shows: the feet and the planned footholds."""
    return np.vstack([feet.feet[k, :, :2], *[xy for p in planned.values() for _, xy in p]])


def top_view(
    title: str,
    cfg: RobotConfig,
    feet: Feet,
    k: int,
    terrain: Terrain | None,
    legs: tuple[int, ...],
    planned: Planned,
    notes: dict[int, str] | None = None,
) -> Figure:
    """The robot at sample `k` from above over the terrain, with the `planned` footholds."""
    fig = Figure(title, "world x (m)", "world y (m)", height=620, equal_aspect=True)
    draw_terrain(fig, terrain, view_points(feet, k, planned))
    draw_robot_top(fig, cfg, feet, k, legs, notes)
    draw_planned(fig, planned, "this step's footholds (+), earlier (o)")
    return fig


def footholds_of(log: RunLog, legs: tuple[int, ...], until: float = math.inf) -> Planned:
    """leg -> [(t, world xy)] of its predicted footholds planned before `until` (s)."""
    out: Planned = {leg: [] for leg in legs}
    for t, fh in zip(log.times("control/footholds"), log.get("control/footholds"), strict=True):
        for leg, xy in zip(fh.legs, fh.world_xy, strict=True):
            if int(leg) in out and t <= until:
                out[int(leg)].append((float(t), np.asarray(xy)))
    return out


def plan_times(log: RunLog, leg: int) -> list[float]:
    """When each swing of `leg` was planned (s): its control/footholds stamps."""
    times = log.times("control/footholds")
    return [float(t) for t, fh in zip(times, log.get("control/footholds"), strict=True)
            if leg in fh.legs]  # fmt: skip


def fig9_step_positions(
    log: RunLog, cfg: RobotConfig, feet: Feet | None, terrain: Terrain | None
) -> Figure | Skipped:
    """Fig. 9: the robot from above in mid-run as it starts a step of legs 1, 3, 5, with the
    footholds the planner predicted for them: the ones taken (o) and this step's (+)."""
    plans = plan_times(log, FIG10_LEGS[0])
    if feet is None or not plans:
        return Skipped("no control/footholds or foot positions (truth/state, control/feet)")
    t_plan = plans[len(plans) // 2]
    k = feet.index(t_plan)
    title = f"Fig. 9 analogue: steps of legs {legs_named(cfg, FIG10_LEGS)}, t = {t_plan:.1f} s"
    planned = footholds_of(log, FIG10_LEGS, t_plan)
    return top_view(title, cfg, feet, k, terrain, FIG10_LEGS, planned)


def fig10_footholds(log: RunLog, cfg: RobotConfig) -> Figure | Skipped:
    """Fig. 10: each predicted foothold of legs 1, 3, 5 (+) joined to the foot tip where its
    swing landed (o), matched as the summary's foothold error is (`runlog.landings`)."""
    footholds = footholds_of(log, FIG10_LEGS)
    if not any(footholds.values()):
        return Skipped("no control/footholds")
    landed = [x for x in landings(log, cfg)[0] if x.leg in FIG10_LEGS]
    legs = legs_named(cfg, FIG10_LEGS)
    if landed:
        err_mm = np.mean([landing_error_mm(x) for x in landed])
        title = f"Fig. 10 analogue: predicted (+) vs actual (o) footholds of legs {legs}"
        title += f", mean error {err_mm:.0f} mm"
    else:
        title = f"Fig. 10 analogue: predicted footholds (+) of legs {legs}, no truth/touchdown"
    fig = Figure(title, "world x (m)", "world y (m)", height=620, equal_aspect=True)
    if landed:
        fig.segments(
            np.array([x.predicted for x in landed]), np.array([x.tip[:2] for x in landed]), GREY
        )
    for leg, plans in footholds.items():
        pred = np.array([xy for _, xy in plans]).reshape(-1, 2)
        actual = np.array([x.tip[:2] for x in landed if x.leg == leg]).reshape(-1, 2)
        label = f"leg {leg} {leg_name(cfg, leg)}"
        if actual.size:
            fig.scatter(actual[:, 0], actual[:, 1], PALETTE[leg - 1], label)
        fig.scatter(
            pred[:, 0], pred[:, 1], PALETTE[leg - 1], None if actual.size else label, cross=True
        )
    return fig


def side_profile(terrain: Terrain | None, x: np.ndarray, y: float) -> np.ndarray | None:
    """Terrain height (mm) along world x at world y, None without terrain."""
    return None if terrain is None else 1000 * terrain_height(terrain, x, np.full_like(x, y))


def fig11_even_step(
    log: RunLog, cfg: RobotConfig, feet: Feet | None, terrain: Terrain | None
) -> list[Figure] | Skipped:
    """Fig. 11: the robot as the 7th step of legs 2, 4, 6 lands: from above with their
    predicted footholds (o, the last +), and from the side: those feet's paths to here over
    the terrain under each, their footholds on the floor (+) as the paper's circles are."""
    plans = plan_times(log, FIG11_LEGS[0])
    if feet is None or not plans:
        return Skipped("no control/footholds or foot positions (truth/state, control/feet)")
    n = min(FIG11_STEP, len(plans))
    k = feet.landed(feet.index(plans[n - 1]), FIG11_LEGS)
    t_land = float(feet.t[k])
    planned = footholds_of(log, FIG11_LEGS, plans[n - 1])
    step = f"step {n}" + ("" if n == FIG11_STEP else f" (the log has {n})")
    legs = legs_named(cfg, FIG11_LEGS)
    title = f"Fig. 11 analogue: legs {legs} land at their {step}, t = {t_land:.1f} s"
    top = top_view(title, cfg, feet, k, terrain, FIG11_LEGS, planned)
    side = Figure(
        f"Side view ({feet.source}): the feet's paths to here, footholds on the floor (+)",
        "world x (m)",
        feet.z_label,
        height=420,
    )
    xs = view_points(feet, k, planned)[:, 0]
    x = np.arange(xs.min() - 0.1, xs.max() + 0.1, PROFILE_STEP_M)
    ground = "terrain under each foot"
    for leg in FIG11_LEGS:
        profile = side_profile(terrain, x, float(feet.feet[k, leg - 1, 1]))
        if profile is not None:
            side.line(x, profile, GREY, ground, thickness=1)
            ground = None
    for leg, plans in planned.items():
        color, path = PALETTE[leg - 1], feet.feet[: k + 1, leg - 1]
        side.line(path[:, 0], 1000 * path[:, 2], color, f"leg {leg} {leg_name(cfg, leg)}")
        if plans:
            xy = np.array([p for _, p in plans])
            side.scatter(xy[:, 0], np.zeros(len(xy)), color, size=5, cross=True)
    return [top, side]


def fig12_height_x(
    cfg: RobotConfig, feet: Feet | None, terrain: Terrain | None
) -> Figure | Skipped:
    """Fig. 12: leg 6's foot height against its x, over the terrain under its track."""
    if feet is None:
        return Skipped("no foot positions (truth/state, control/feet)")
    track = feet.feet[:, FIG12_LEG - 1]
    fig = Figure(
        f"Fig. 12 analogue: height of leg {legs_named(cfg, [FIG12_LEG])} against x ({feet.source})",
        "world x (m)",
        feet.z_label,
    )
    if terrain is not None:
        ground = 1000 * terrain_height(terrain, track[:, 0], track[:, 1])
        fig.line(track[:, 0], ground, GREY, "terrain under the foot", thickness=1)
    fig.line(track[:, 0], 1000 * track[:, 2], PALETTE[FIG12_LEG - 1], f"leg {FIG12_LEG}")
    return fig


def obstacle_moment(feet: Feet, terrain: Terrain | None) -> tuple[int, np.ndarray]:
    """The first sample with the most support feet above the floor while another support foot
    stands on it (the robot among obstacles, not on a platform; any sample where it never
    is), and those legs: above by `ON_OBSTACLE_M`, measured from the terrain under the foot
    where known (the floor is 0), else from the lowest foot of the run."""
    z = feet.feet[..., 2]
    if terrain is not None:
        above = terrain_height(terrain, feet.feet[..., 0], feet.feet[..., 1]) > ON_OBSTACLE_M
    else:
        above = z - z.min() > ON_OBSTACLE_M
    up = above & feet.support
    count = up.sum(axis=1)
    among = (~above & feet.support).any(axis=1)
    k = int(np.argmax(np.where(among, count, -1) if (among & (count > 0)).any() else count))
    return k, np.flatnonzero(up[k]) + 1


def fig13_obstacles(
    cfg: RobotConfig, feet: Feet | None, terrain: Terrain | None
) -> Figure | Skipped:
    """Fig. 13: the robot from above when the most feet stand on the obstacles
    (`obstacle_moment`), those legs named in the title with their height; the terrain shaded
    under it."""
    if feet is None:
        return Skipped("no foot positions (truth/state, control/feet)")
    k, legs = obstacle_moment(feet, terrain)
    if not legs.size:
        return Skipped(f"no support foot ever stood {1000 * ON_OBSTACLE_M:.0f} mm above the floor")
    ground = "" if terrain is not None else ", no terrain in the log"
    title = f"Fig. 13 analogue: legs {legs_named(cfg, legs.tolist())} on the obstacles, "
    title += f"t = {feet.t[k]:.1f} s{ground}"
    notes = {int(leg): f": z {1000 * feet.feet[k, leg - 1, 2]:.0f} mm" for leg in legs}
    return top_view(title, cfg, feet, k, terrain, tuple(range(1, 7)), {}, notes)


def fig14_height_t(cfg: RobotConfig, feet: Feet | None) -> Figure | Skipped:
    """Fig. 14: the foot heights of legs 1, 2, 3 against time."""
    if feet is None:
        return Skipped("no foot positions (truth/state, control/feet)")
    fig = Figure(
        f"Fig. 14 analogue: heights of legs {legs_named(cfg, FIG14_LEGS)} ({feet.source})",
        "time (s)",
        feet.z_label,
    )
    for leg in FIG14_LEGS:
        fig.line(feet.t, 1000 * feet.feet[:, leg - 1, 2], PALETTE[leg - 1], f"leg {leg}")
    return fig
