"""The height node: at each tripod touchdown, a depth snapshot and the terrain heights of the
next footholds (paper sec. 3.1.3).

Inputs: control/footholds, the trigger (an event, its inputs resolved at the clock of its
stamp); sensors/depth of that tick (`Timing.THIS_TICK`: in lockstep exactly the frame that
tick's clock lists in `sources`, so the choice does not depend on delivery order; at most
timing.max_age_depth_s old); control/feet (the planner's per-tick world body pose estimate)
and sensors/imu (the body's roll and pitch), both kept as short histories, complete up to the
previous tick's feet and this tick's IMU sample (the depth frame is older than both). Each
request (1) stores a snapshot of its tick's depth frame, (2) computes the heights of the
requested footholds and of the points along their swing paths (`Footholds.path_xy`, in
the same pass), (3) publishes height/reply stamped with the request's stamp, which the
planner waits for.

The snapshot's pose is the planner's estimate interpolated at the depth frame's own stamp
(the frame is older than the touchdown). Not the raw LPS: it comes at ~10 Hz with ~5 mm noise
and no yaw, and the footholds to look up are predicted in the planner's estimate, so tagging
the snapshots with that same estimate keeps both in one frame (a slow estimate error moves
footholds and terrain alike). The LPS is therefore not needed here; the IMU gives the body's
roll and pitch at the frame's stamp (`frames.tilt_rotation`; without a sample there the body
is taken as level, the paper's premise, and `snapshot_level` counted). Both histories are fed
on the receiving threads, so they are never behind a request.
"""

from __future__ import annotations

import argparse
import collections
import threading
import time

import numpy as np

from services.height.depth import prepare_depth
from services.height.frames import CameraMount
from services.height.ring import LEVEL, PoseHistory, SnapshotRing, same_view
from services.height.search import Heights, Sweep, terrain_heights
from shared.messages import DepthImage, Footholds, FootTargets, HeightReply, Imu
from shared.runtime import Node, Service, Tick, Timing, service_main

PLANNER_INITIALISING = "initialising"  # FootTargets.state while the planner has no pose


class Latency:
    """Rolling median and p99 of a duration (ms), for the status details."""

    def __init__(self, window: int = 1000) -> None:
        self._ms: collections.deque[float] = collections.deque(maxlen=window)

    def add(self, seconds: float) -> None:
        self._ms.append(seconds * 1e3)

    def summary(self) -> dict[str, float | int]:
        if not self._ms:
            return {"median": 0.0, "p99": 0.0, "n": 0}
        ms = np.fromiter(self._ms, float)
        return {
            "median": round(float(np.median(ms)), 4),
            "p99": round(float(np.percentile(ms, 99)), 4),
            "n": len(ms),
        }


class HeightNode:
    """Snapshot ring, pose history and the height query behind the bus handlers."""

    def __init__(self, node: Node, sweep: Sweep) -> None:
        cfg = node.cfg
        self.node = node
        self.mount = CameraMount.from_config(cfg.camera)
        self.candidates = sweep.heights()
        self.ring = SnapshotRing(cfg.camera.snapshots)
        self.poses = PoseHistory()
        self.attitudes = PoseHistory(angles=(0, 1))  # roll, pitch
        self.pose_tolerance_s = cfg.timing.max_age_feet_s
        self.query = Latency()
        self.reply = Latency()
        self.depth = node.subscribe(
            "sensors/depth", Timing.THIS_TICK, max_age_s=cfg.timing.max_age_depth_s
        )
        # The planner publishes this tick's feet only after the reply: the previous tick's.
        self.feet = node.subscribe("control/feet", Timing.PREVIOUS_TICK)
        self.imu = node.subscribe("sensors/imu", Timing.THIS_TICK)
        self._poses_lock = threading.Lock()
        self.feet.listen(self.on_feet)  # on the receiving thread: the history is never behind
        self.imu.listen(self.on_imu)
        self.requests = node.subscribe("control/footholds")
        node.state = "waiting_depth"

    def service(self) -> Service:
        return Service(outputs=["height/reply"], on={self.requests: self.on_footholds})

    def on_feet(self, msg: FootTargets | Footholds) -> None:
        if isinstance(msg, FootTargets) and msg.state == PLANNER_INITIALISING:
            return  # no pose yet (zeros): it must never tag a snapshot
        with self._poses_lock:
            self.poses.add(msg.stamp, msg.body_pose)

    def on_imu(self, msg: Imu) -> None:
        with self._poses_lock:
            self.attitudes.add(msg.stamp, np.array([msg.roll, msg.pitch]))

    def frame_of(self, req: Footholds, tick: Tick) -> DepthImage | None:
        """The depth frame of the touchdown's tick, with the pose and attitude histories
        complete up to its stamp; None when there is none fresh."""
        image = tick[self.depth]
        if image is not None:
            tick.resolve(self.feet, self.imu)  # the histories are complete up to the frame
        return image

    def on_footholds(self, req: Footholds, tick: Tick) -> list[HeightReply]:
        t0 = time.perf_counter()
        node = self.node
        node.bus_time = req.stamp
        node.counters.add("requests")
        self.on_feet(req)  # the request carries the pose at its own stamp too
        if len(self.ring) and self.ring.view().stamp[-1] > req.stamp:  # time went back
            self.ring.clear()
        image = self.frame_of(req, tick)
        if image is not None:
            self.take_snapshot(image)
        n_feet, n_path = len(req.legs), len(req.path_legs)
        if len(req.world_xy) == n_feet and len(req.path_xy) == n_path:
            t1 = time.perf_counter()
            points = np.concatenate([req.world_xy, req.path_xy])  # one pass for both
            both = terrain_heights(points, self.ring.view(), self.mount, self.candidates)
            self.query.add(time.perf_counter() - t1)
            heights, path = both.split(n_feet)
        else:
            node.counters.add("bad_requests")
            node.log_limited("bad_request", f"footholds step {req.step_index}: legs != world_xy")
            heights, path = Heights.unknown(n_feet), Heights.unknown(n_path)
        reply = HeightReply(
            stamp=req.stamp,
            step_index=req.step_index,
            legs=req.legs.astype(np.int64),
            height=heights.height,
            valid=heights.valid,
            snapshot=heights.seq,
            snapshot_age_s=np.where(heights.valid, req.stamp - heights.stamp, 0.0),
            path_height=path.height,
            path_valid=path.valid,
        )
        node.counters.add("footholds_valid", int(heights.valid.sum()))
        node.counters.add("footholds_unknown", int((~heights.valid).sum()))
        node.counters.add("path_points_unknown", int((~path.valid).sum()))
        self.reply.add(time.perf_counter() - t0)
        node.details.update(
            height_query_ms=self.query.summary(),
            reply_ms=self.reply.summary(),
            snapshots=len(self.ring),
        )
        node.state = "running" if len(self.ring) else "waiting_depth"
        return [reply]

    def take_snapshot(self, image: DepthImage) -> None:
        """Store the frame with the pose and attitude at its stamp, unless it is already the
        newest."""
        counters = self.node.counters
        if len(self.ring) and image.stamp <= self.ring.view().stamp[-1]:
            counters.add("snapshot_repeated")  # no new frame since the last touchdown
            return
        with self._poses_lock:
            pose = self.poses.at(image.stamp, self.pose_tolerance_s)
            attitude = self.attitudes.at(image.stamp, self.pose_tolerance_s)
        if attitude is None:
            counters.add("snapshot_level")
            attitude = LEVEL
        if pose is None:
            counters.add("snapshot_no_pose")
            return
        if len(self.ring) and same_view(self.ring.view().pose[-1], pose):
            counters.add("snapshot_same_view")
            return
        depth = prepare_depth(
            image.depth, self.node.cfg.camera.median_filter_px, self.node.cfg.camera.fill_holes
        )
        intrinsics = np.array([image.fx, image.fy, image.cx, image.cy])
        self.ring.push(depth, image.depth_scale_m, intrinsics, pose, image.stamp, attitude)
        counters.add("snapshots_taken")


def _positive(text: str) -> float:
    value = float(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"expected metres in (0, 1), got {text}")
    return value


def add_args(p: argparse.ArgumentParser) -> None:
    sweep = Sweep(0.0)
    for name, default, what in (
        ("below", sweep.below_m, "candidate heights reach this far below the ground (m)"),
        ("above", sweep.above_m, "candidate heights reach this far above the ground (m)"),
        ("step", sweep.step_m, "candidate height step (m; 2-5 mm)"),
    ):
        p.add_argument(f"--sweep-{name}-m", type=_positive, default=default, help=what)


def build(node: Node, args: argparse.Namespace) -> Service:
    sweep = Sweep(
        ground_m=-node.cfg.gait.body_height_m,
        below_m=args.sweep_below_m,
        above_m=args.sweep_above_m,
        step_m=args.sweep_step_m,
    )
    return HeightNode(node, sweep).service()


def main() -> int:
    return service_main(
        "height",
        "Height adaptation: terrain heights at the next footholds (eqs. 11-14).",
        build,
        add_args,
    )
