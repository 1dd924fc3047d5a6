"""Benchmark of the height query: one request for three footholds (a tripod's next step)
against six 848 x 480 snapshots (a floor and two boxes, rendered analytically from the camera
model along a straight walk), the vectorised search beside the plain-loop reference.

    python -m services.height.bench [--json] [--repeat N]

`--json` prints exactly {"median_ms": ..., "plain_loop_median_ms": ..., "ratio": ...}.
Targets: median under 1 ms, ratio >= 50. Reported, never asserted.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import numpy as np

from services.height.frames import CameraMount
from services.height.reference import terrain_heights_loop
from services.height.ring import SnapshotRing, Snapshots
from services.height.search import Sweep, terrain_heights
from services.height.synthetic import D435_848, box_on_floor, render_depth
from shared.config import RobotConfig
from shared.geometry import TRIPOD_A, neutral_feet, rot_z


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


def median_ms(fn: Callable[[], object], repeat: int) -> float:
    fn()  # warm up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e3


def run(repeat: int) -> dict[str, float]:
    snaps, world_xy, mount, candidates = scene(RobotConfig())
    fast = terrain_heights(world_xy, snaps, mount, candidates)
    plain = terrain_heights_loop(world_xy, snaps, mount, candidates)
    if not (np.array_equal(fast.valid, plain.valid) and np.allclose(fast.height, plain.height)):
        raise SystemExit(f"bench: vectorised {fast} != plain loop {plain}")
    vec = median_ms(lambda: terrain_heights(world_xy, snaps, mount, candidates), repeat)
    loop = median_ms(
        lambda: terrain_heights_loop(world_xy, snaps, mount, candidates), max(5, repeat // 10)
    )
    return {
        "median_ms": round(vec, 4),
        "plain_loop_median_ms": round(loop, 4),
        "ratio": round(loop / vec, 1),
        "heights_m": [round(h, 4) for h in fast.height.tolist()],
        "snapshots_used": fast.seq.tolist(),
        "candidates": len(candidates),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m services.height.bench", description=__doc__)
    p.add_argument("--json", action="store_true", help="print only the three timing figures")
    p.add_argument("--repeat", type=int, default=300, help="timed runs of the vectorised query")
    args = p.parse_args(argv)
    result = run(args.repeat)
    if args.json:
        keys = ("median_ms", "plain_loop_median_ms", "ratio")
        print(json.dumps({k: result[k] for k in keys}))
    else:
        for k, v in result.items():
            print(f"{k:>22}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
