"""Benchmark of the height query: one request for three footholds (a tripod's next step)
against six 848 x 480 snapshots (a floor and two boxes, rendered analytically from the camera
model along a straight walk), timed three ways in one run, and the planner's whole request:

  request_median_ms      the vectorised search for what the planner asks at a touchdown: the
                         three footholds, 15 points along each of their swings and a 5 x 5
                         probe grid around each foothold of the next two steps (198 points)

  median_ms              the vectorised search (search.terrain_heights), one numpy pass a
                         snapshot
  plain_loop_median_ms   the same query as a plain Python loop over the candidate heights
                         (reference.terrain_heights_plain_loop): every snapshot, foothold
                         and candidate, with the same helpers on one element at a time
  ratio                  plain_loop_median_ms / median_ms
  scalar_loop_median_ms  the strongest pure-Python baseline (reference.terrain_heights_scalar):
                         scalar math, newest snapshot first, top candidate down, stops at the
                         first crossing, so it evaluates only part of the sweep
  scalar_ratio           scalar_loop_median_ms / median_ms

    python -m services.height.bench [--json] [--repeat N] [--loop-repeat M]

Each figure is the median of N timed runs (M for the slow plain loop), after one untimed
warm-up run; all three implementations must agree before anything is timed. `--json` prints
{"median_ms": ..., "request_median_ms": ..., "plain_loop_median_ms": ..., "ratio": ...,
"scalar_loop_median_ms": ..., "scalar_ratio": ...}. Targets: median under 1 ms,
ratio >= 50. Reported, never asserted.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import numpy as np

from services.height.frames import CameraMount
from services.height.reference import terrain_heights_plain_loop, terrain_heights_scalar
from services.height.ring import SnapshotRing, Snapshots
from services.height.search import Heights, Sweep, terrain_heights
from services.height.synthetic import D435_848, box_on_floor, render_depth
from shared.config import RobotConfig
from shared.geometry import TRIPOD_A, TRIPOD_B, neutral_feet, rot_z

JSON_KEYS = (
    "median_ms",
    "request_median_ms",
    "plain_loop_median_ms",
    "ratio",
    "scalar_loop_median_ms",
    "scalar_ratio",
)
EXPLAIN = {
    "median_ms": "vectorised search, one numpy pass a snapshot over all candidates",
    "request_median_ms": "the same for the planner's whole request (request_points)",
    "plain_loop_median_ms": "the same query as a plain Python loop over every candidate",
    "ratio": "plain_loop_median_ms / median_ms",
    "scalar_loop_median_ms": "scalar pure-Python loop, stops at the first crossing",
    "scalar_ratio": "scalar_loop_median_ms / median_ms",
}


def scene(cfg: RobotConfig) -> tuple[Snapshots, np.ndarray, CameraMount, np.ndarray]:
    """Six snapshots one step apart, and the tripod-A footholds of the next step."""
    mount = CameraMount.from_config(cfg.camera)
    step = cfg.gait.step_size_m
    boxes = (box_on_floor(0.85, -0.2, 0.3, 0.3, 0.05), box_on_floor(0.55, 0.3, 0.2, 0.2, 0.03))
    ring = SnapshotRing()
    for k in range(ring.size):
        pose = np.array([k * step, 0.004 * k, cfg.gait.body_height_m, 0.01 * k])
        depth = render_depth(pose, mount, D435_848, boxes, cfg.camera.min_range_m)
        ring.push(depth, 0.001, D435_848.array, pose, 0.5 * k)
    snaps = ring.view()
    legs = np.array(TRIPOD_A) - 1
    # where the swing feet land: half a step ahead of neutral, after the body moved a step
    feet = neutral_feet(cfg)[legs, :2] + [1.5 * step, 0.0]
    newest = snaps.pose[-1]
    world_xy = feet @ rot_z(newest[3])[:2, :2].T + newest[:2]
    return snaps, world_xy, mount, Sweep(-cfg.gait.body_height_m).heights()


PATH_POINTS = 15  # points along each swing (the planner's clearance check)
PROBE_PITCH_M = 0.012  # m, spacing of the 5 x 5 probe grid around a next step's foothold
PROBE_HALF = 2  # pitches either side of the foothold


def request_points(cfg: RobotConfig, world_xy: np.ndarray, newest: np.ndarray) -> np.ndarray:
    """(198, 2) world points (m) shaped like the planner's request at a touchdown: the
    footholds, PATH_POINTS along each swing from the foot's place a step behind, and a probe
    grid around each foothold of this step and of the other tripod's next one."""
    step = cfg.gait.step_size_m
    back = rot_z(newest[3])[:2, 0] * step  # one step along the body's heading
    fractions = np.linspace(0.0, 1.0, PATH_POINTS)[:, None, None]
    paths = (world_xy - back) + fractions * back  # (PATH_POINTS, 3, 2)
    others = np.array(TRIPOD_B) - 1
    nxt = neutral_feet(cfg)[others, :2] + [2.0 * step, 0.0]
    nxt = nxt @ rot_z(newest[3])[:2, :2].T + newest[:2]
    k = np.arange(-PROBE_HALF, PROBE_HALF + 1) * PROBE_PITCH_M
    grid = np.stack(np.meshgrid(k, k), axis=-1).reshape(-1, 2)
    probes = (np.concatenate([world_xy, nxt])[:, None] + grid).reshape(-1, 2)
    return np.concatenate([world_xy, paths.transpose(1, 0, 2).reshape(-1, 2), probes])


def median_ms(fn: Callable[[], object], repeat: int) -> float:
    fn()  # warm up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e3


def same(a: Heights, b: Heights) -> bool:
    """Equal validity and snapshot choice, heights within 1e-9 m."""
    return (
        np.array_equal(a.valid, b.valid)
        and np.array_equal(a.seq, b.seq)
        and np.allclose(a.height, b.height, rtol=0.0, atol=1e-9)
    )


def run(repeat: int, loop_repeat: int) -> dict[str, object]:
    snaps, world_xy, mount, candidates = scene(RobotConfig())
    args = (world_xy, snaps, mount, candidates)
    fast = terrain_heights(*args)
    for name, fn in (("plain", terrain_heights_plain_loop), ("scalar", terrain_heights_scalar)):
        other = fn(*args)
        if not same(fast, other):
            raise SystemExit(f"bench: vectorised {fast} != {name} loop {other}")
    vec = median_ms(lambda: terrain_heights(*args), repeat)
    points = request_points(RobotConfig(), world_xy, snaps.pose[-1])
    request = median_ms(lambda: terrain_heights(points, *args[1:]), repeat)
    plain = median_ms(lambda: terrain_heights_plain_loop(*args), loop_repeat)
    scalar = median_ms(lambda: terrain_heights_scalar(*args), repeat)
    return {
        "median_ms": round(vec, 4),
        "request_median_ms": round(request, 4),
        "request_points": len(points),
        "plain_loop_median_ms": round(plain, 4),
        "ratio": round(plain / vec, 1),
        "scalar_loop_median_ms": round(scalar, 4),
        "scalar_ratio": round(scalar / vec, 1),
        "repeats": f"{repeat} (vectorised, scalar loop), {loop_repeat} (plain loop)",
        "heights_m": [round(h, 4) for h in fast.height.tolist()],
        "snapshots_used": fast.seq.tolist(),
        "candidates": len(candidates),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m services.height.bench",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--json", action="store_true", help="print only the five timing figures as JSON")
    p.add_argument(
        "--repeat",
        type=int,
        default=200,
        help="timed runs of the vectorised query and of the scalar loop (default 200)",
    )
    p.add_argument(
        "--loop-repeat",
        type=int,
        default=20,
        help="timed runs of the plain loop, ~50 ms each (default 20)",
    )
    args = p.parse_args(argv)
    if args.repeat < 1 or args.loop_repeat < 1:
        p.error("--repeat and --loop-repeat must be >= 1")
    result = run(args.repeat, args.loop_repeat)
    if args.json:
        print(json.dumps({k: result[k] for k in JSON_KEYS}))
    else:
        for k, v in result.items():
            note = f"  ({EXPLAIN[k]})" if k in EXPLAIN else ""
            print(f"{k:>22}: {v}{note}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
