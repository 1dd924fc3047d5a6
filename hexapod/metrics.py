"""Run metrics computed from an MCAP log alone, the same way for simulated and real runs
(design point 8). Ground-truth metrics appear only when the log has `truth/` keys.

Conventions: `travel_direction_deg` is the direction of the overall displacement relative to
the start yaw (so it compares with the crab angle); `body_height_error_mm` is the largest
deviation of the body's height from the planner's rule over its supporting feet
(`gait.body_height_m` over their mean, at least the reach's apex room over the highest:
services.planner.heights.body_height_target), after the first `SETTLE_S` seconds (the drop
onto the feet at spawn is not walking).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from hexapod.recording import recording_summary
from hexapod.runlog import RunLog, footings, landing_error_mm, landings, read_log
from services.planner.heights import body_height_target
from services.planner.reach import ReachCeiling
from shared import messages as m
from shared.config import RobotConfig
from shared.geometry import neutral_feet
from shared.mcaplog import Recording

SETTLE_S = 1.0
FALL_TILT_DEG = 45.0
STANDSTILL_MPS = 0.005
STANDSTILL_S = 0.2  # long enough to tell a stop from a slow moment of the stride


def _stats(values: list[float] | np.ndarray) -> dict[str, float] | None:
    v = np.abs(np.asarray(values, dtype=float))
    if v.size == 0:
        return None
    return {
        "rms": round(float(np.sqrt(np.mean(v**2))), 3),
        "max": round(float(v.max()), 3),
        "n": int(v.size),
    }


def _core(log: RunLog, cfg: RobotConfig) -> dict[str, Any]:
    clocks: list[m.Clock] = log.get("clock")
    runs: list[m.RunInfo] = log.get("run")
    end = next((r for r in reversed(runs) if r.event == "end"), None)
    sim_time = clocks[-1].stamp if clocks else 0.0
    wall = float(end.details.get("wall_time_s", 0.0)) if end else 0.0
    period = clocks[-1].period_s if clocks else cfg.control_period_s
    out: dict[str, Any] = {
        "scenario": runs[0].scenario if runs else None,
        "sim_time_s": round(sim_time, 3),
        "wall_time_s": round(wall, 3),
        "real_time_factor": round(sim_time / wall, 2) if wall > 0 else None,
        "control_rate_hz": round(1.0 / period, 3),
        "ticks": len(clocks),
        "missed_ticks": end.missed_ticks if end else None,
        "decode_errors": {s: st.counters.get("decode_errors", 0) for s, st in log.status.items()},
        "cpu_percent": _cpu_percent(log),
        "undecodable_in_log": log.undecodable,
    }
    if "guidance" in log.status:  # commands turned toward: the camera's cover (guidance/cover.py)
        out["crab_turns"] = log.status["guidance"].counters.get("crab_turns", 0)
    return out


def _cpu_percent(log: RunLog) -> dict[str, float]:
    """Each service's CPU use over its life (% of one core), from its last status; the first
    second (imports, set-up) is part of it, so short runs read high."""
    out = {}
    for service, st in sorted(log.status.items()):
        cpu, up = st.details.get("cpu_s"), st.details.get("up_s")
        if cpu is not None and up:
            out[service] = round(100.0 * cpu / up, 1)
    return out


def _truth(log: RunLog, cfg: RobotConfig) -> dict[str, Any]:
    states: list[m.TruthState] = log.get("truth/state")
    if not states:
        return {}
    t = np.array([s.stamp for s in states])
    pos = np.array([s.position for s in states])
    rpy = np.degrees(np.array([s.rpy for s in states]))
    d = pos[-1, :2] - pos[0, :2]
    yaw0 = math.radians(rpy[0, 2])
    direction = math.degrees(math.atan2(d[1], d[0]) - yaw0)
    direction = (direction + 180.0) % 360.0 - 180.0
    settled = t >= t[0] + SETTLE_S
    heights = []
    room = ReachCeiling.of(cfg).apex_room(neutral_feet(cfg), cfg.gait.step_height_m)
    for s, ok in zip(states, settled, strict=True):
        if ok and s.contact.any():
            ground = s.feet[s.contact, 2] - cfg.leg.foot_radius_m
            heights.append(s.position[2] - body_height_target(ground, cfg.gait, room))
    fell = any(s.body_ground_contact for s in states) or bool(
        np.any(np.abs(rpy[:, :2]) > FALL_TILT_DEG)
    )
    return {
        "distance_m": round(float(np.hypot(*d)), 4),
        "travel_direction_deg": round(direction, 2),
        "max_abs_roll_deg": round(float(np.abs(rpy[settled, 0]).max(initial=0.0)), 3),
        "max_abs_pitch_deg": round(float(np.abs(rpy[settled, 1]).max(initial=0.0)), 3),
        "body_height_error_mm": round(1000 * float(np.abs(heights).max(initial=0.0)), 2),
        "body_tilt_deg": {"roll": _stats(rpy[settled, 0]), "pitch": _stats(rpy[settled, 1])},
        "yaw_change_deg": round(float(rpy[-1, 2] - rpy[0, 2]), 2),
        "fell": fell,
    }


def _footholds(log: RunLog, cfg: RobotConfig) -> dict[str, Any]:
    if not log.get("control/footholds"):
        return {}
    landed, missed = landings(log, cfg)
    errors = [landing_error_mm(x) for x in landed]
    replies = {r.step_index: r for r in log.get("height/reply")}
    h_err, unknown = [], 0
    for x in landed:
        r = replies.get(x.step_index)
        if r is None:
            continue
        j = int(np.flatnonzero(r.legs == x.leg)[0])
        if r.valid[j]:
            h_err.append(1000 * (float(r.height[j]) - x.touchdown.terrain_height))
        else:
            unknown += 1
    query = {}
    if "height" in log.status:
        query = log.status["height"].details.get("height_query_ms", {})
    planner = log.status["planner"].details if "planner" in log.status else {}
    return {
        "foothold_error_mm": _stats(errors),
        "swings_without_touchdown": missed,
        "terrain_height_error_mm": _stats(h_err),
        "unknown_heights": unknown,
        "swing_collisions": len(log.get("truth/collision")),
        # swings raised over terrain under their path, and those left short of it (reach)
        "raised_swings": planner.get("raised_swings", 0),
        "swing_clearance_short": planner.get("swing_clearance_short", 0),
        # footholds moved off an edge (Footholds.shift_xy; the error above is of the moved one)
        "moved_footholds": _moved(log.get("control/footholds")),
        "height_query_ms": query,
    }


def _footing(log: RunLog) -> dict[str, Any]:
    """The planner's account of its landings from control/feet (`runlog.footings`): by footing
    (measured, declared flat, blind), `blind_landings` apart so that one shows at a glance,
    and `blind_holds`, the steps it did not take for a blind foothold."""
    account = footings(log)
    if not account.kept:
        return {}  # no planner account (no planner, or a recording from before it)
    return {
        "landings": account.counts,
        "blind_landings": account.counts["blind"],
        "blind_holds": account.holds,
    }


def _moved(footholds: list[Any]) -> dict[str, Any]:
    """How many footholds were moved off an edge and how far (mm)."""
    shifts = [1000 * float(np.hypot(*d)) for fh in footholds for d in fh.shift_xy]
    moved = [d for d in shifts if d > 0.0]
    return {"count": len(moved), "shift_mm": _stats(moved)}


def _cross_track(points: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    """Distance of each point to the nearest segment of the polyline (m)."""
    best = np.full(len(points), np.inf)
    for a, b in itertools.pairwise(waypoints):
        ab = b - a
        s = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + s[:, None] * ab), axis=1))
    return best


def _guidance(log: RunLog, cfg: RobotConfig) -> dict[str, Any]:
    progress: list[m.GuidanceProgress] = log.get("guidance/progress")
    if not progress or progress[-1].waypoints_total == 0:
        return {}
    last = progress[-1]
    done = next((p for p in progress if p.done), None)
    out: dict[str, Any] = {
        "waypoints_reached": last.waypoints_reached,
        "waypoints_total": last.waypoints_total,
        "completion_time_s": round(done.stamp, 3) if done else None,
    }
    tracks: list[m.Mission] = log.get("guidance/mission")
    states: list[m.TruthState] = log.get("truth/state")
    if states and tracks:
        # Truth against the last mission's ground track, from its start to done.
        start = tracks[-1].stamp
        pts = np.array(
            [
                s.position[:2]
                for s in states
                if s.stamp >= start and (not done or s.stamp <= done.stamp)
            ]
        )
        out["cross_track_error_m"] = _stats(_cross_track(pts, tracks[-1].waypoints))
    else:
        walking = [p.cross_track_m for p in progress if not p.done]
        out["cross_track_error_m"] = _stats(walking)
    out.update(_stale_stops(log, cfg))
    return out


def _stale_stops(log: RunLog, cfg: RobotConfig) -> dict[str, Any]:
    """How the robot stopped in each LPS dropout: two valid fixes further apart than
    timing.max_age_lps_s (the age at which guidance must stand still).

    `stopped_on_stale_s`: time from the last fix before a dropout to standstill, the start of
    the first STANDSTILL_S window after it with truth planar speed below STANDSTILL_MPS; the
    window must start before the fix returns (a robot that only stops later did not stop on
    the stale fix). The worst dropout counts; None if it never stood still in one (or no
    dropout: `lps_dropouts` tells). `drift_while_stale_m`: how far the body then moved from
    where it stood until the fix returned (it stays stopped, not just for one window).
    """
    fixes = [f.stamp for f in log.get("sensors/lps") if f.valid]
    states: list[m.TruthState] = log.get("truth/state")
    gaps = [(a, b) for a, b in itertools.pairwise(fixes) if b - a > cfg.timing.max_age_lps_s]
    out: dict[str, Any] = {
        "lps_dropouts": len(gaps),
        "stopped_on_stale_s": None,
        "drift_while_stale_m": None,
    }
    if not gaps or len(states) < 2:
        return out
    t = np.array([s.stamp for s in states])
    p = np.array([s.position[:2] for s in states])
    slow = np.linalg.norm(np.diff(p, axis=0), axis=1) < STANDSTILL_MPS * np.diff(t)
    win = max(1, round(STANDSTILL_S / float(np.median(np.diff(t)))))
    # still[k]: slow over the intervals k .. k + win - 1, i.e. from t[k] for STANDSTILL_S
    runs = np.convolve(slow.astype(int), np.ones(win, dtype=int), "valid")
    still = np.flatnonzero(runs == win)
    delays, drifts = [], []
    for a, b in gaps:
        k = next((int(k) for k in still if a <= t[k] < b), None)
        if k is None:
            return out
        delays.append(t[k] - a)
        held = p[(t >= t[k]) & (t <= b)]
        drifts.append(np.linalg.norm(held - p[k], axis=1).max())
    return {
        **out,
        "stopped_on_stale_s": round(float(max(delays)), 3),
        "drift_while_stale_m": round(float(max(drifts)), 4),
    }


def summarize(
    path: str | Path, cfg: RobotConfig, duration_s: float | None = None
) -> dict[str, Any]:
    """The run summary of one recording set (see the module docstring for the conventions);
    `duration_s`: the run's, when known (else the sim's announcement in the log)."""
    return summarize_log(read_log(Recording(path)), cfg, duration_s)


def summarize_log(log: RunLog, cfg: RobotConfig, duration_s: float | None = None) -> dict[str, Any]:
    """`summarize` of a log already read (`runlog.read_log`, which keeps its recording)."""
    if log.recording is None:
        raise ValueError("summarize_log needs a log read from a recording (runlog.read_log)")
    out = _core(log, cfg)
    clocks, runs = log.get("clock"), log.get("run")
    out.update(recording_summary(log.recording, clocks, runs, duration_s, log.file_metadata))
    out.update(_truth(log, cfg))
    out.update(_footholds(log, cfg))
    out.update(_footing(log))
    out.update(_guidance(log, cfg))
    return out
