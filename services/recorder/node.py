"""The recorder node: every key of the robot into MCAP (`shared/mcaplog.py` has the format).

The Zenoh callback only stamps, counts and queues a sample (it never blocks: a full queue
drops and counts); the node's main loop writes the queue out and flushes a chunk to disk every
`--flush-s`, so a SIGKILL loses at most that much. SIGTERM/SIGINT drain the queue and finish
the file with its summary and index.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import platform
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

import yaml
import zenoh

from services.recorder.core import BoundedQueue, DropTracker, Sample
from services.recorder.writer import LogSet
from shared import keys, mcaplog
from shared.config import as_dict
from shared.runtime import Node, sequence_of, service_main
from shared.scenario import load_scenario, scenario_path

REPO = Path(__file__).resolve().parents[2]


def add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, type=Path, help="MCAP file to write")
    p.add_argument("--scenario", help="scenario name or file, stored in the log's metadata")
    p.add_argument("--max-bytes", type=int, help="rotate to a new numbered file at this size")
    p.add_argument("--max-seconds", type=float, help="rotate to a new numbered file this often")
    p.add_argument(
        "--flush-s",
        type=float,
        default=0.5,
        help="write the current chunk to disk this often: what a crash may lose (default 0.5)",
    )
    p.add_argument(
        "--queue-mb",
        type=float,
        default=256.0,
        help="write queue bound; samples beyond it are dropped and counted (default 256)",
    )


def software() -> dict[str, str]:
    def version(package: str) -> str:
        try:
            return importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            return ""

    try:
        git = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        git = ""
    return {
        "version": version("hexapod-stack"),
        "git": git,
        "python": platform.python_version(),
        "zenoh": version("eclipse-zenoh"),
        "mcap": version("mcap"),
    }


Metadata = dict[str, dict[str, str]]


def run_metadata(node: Node, args: argparse.Namespace) -> Callable[[int], Metadata]:
    """The metadata records of file `index` of the log set."""
    records = {
        mcaplog.META_RUN_CONFIG: {
            "robot": node.robot,
            "config_yaml": yaml.safe_dump(as_dict(node.cfg), sort_keys=False),
            "set": json.dumps(args.set),
            "config_path": args.config or "",
        },
        mcaplog.META_SOFTWARE: software(),
    }
    if args.scenario:
        records[mcaplog.META_SCENARIO] = {
            "name": load_scenario(args.scenario).name,
            "yaml": scenario_path(args.scenario).read_text(),
        }
    return lambda index: {
        **records,
        mcaplog.META_RECORDER: {"file_index": str(index), "started_ns": str(time.time_ns())},
    }


def build(node: Node, args: argparse.Namespace) -> Callable[[], None]:
    args.out.parent.mkdir(parents=True, exist_ok=True)
    log = LogSet(
        args.out,
        run_metadata(node, args),
        flush_s=args.flush_s,
        max_bytes=args.max_bytes,
        max_seconds=args.max_seconds,
    )
    queue = BoundedQueue(int(args.queue_mb * 1024 * 1024))
    drops = DropTracker()
    lock = threading.Lock()  # Zenoh may call back from several threads

    def on_sample(sample: zenoh.Sample) -> None:
        log_time = time.time_ns()
        if sample.kind != zenoh.SampleKind.PUT:
            return
        key = str(sample.key_expr)
        item = Sample(key, str(sample.encoding), sample.payload.to_bytes(), log_time)
        seq = None if sample.attachment is None else sequence_of(sample.attachment.to_bytes())
        with lock:
            if seq is not None:
                lost = drops.see(key, str(seq[0]), seq[1])
                if lost:
                    node.counters.add("dropped", lost)
                    node.counters.add("dropped_bus", lost)
            if not queue.put(item):
                node.counters.add("dropped")
                node.counters.add("dropped_queue")

    sub = node.session.declare_subscriber(f"{keys.PREFIX}/{node.robot}/**", on_sample)

    def write(items: list[Sample]) -> None:
        for s in items:
            if not log.write(s):
                node.counters.add("no_stamp")
        node.counters.add("recorded", len(items))
        node.counters.add("bytes", sum(len(s.payload) for s in items))

    def step() -> None:
        write(queue.take_all(timeout_s=args.flush_s / 5))
        log.tick()
        with lock:
            node.details.update(
                file=str(log.file.path),
                files=log.index + 1,
                queue_peak_bytes=queue.peak_bytes,
                dropped_by_key=dict(drops.lost),
            )

    def finish() -> None:
        sub.undeclare()
        write(queue.take_all(timeout_s=0.0))
        log.close()
        node.log.info("finished %s (%d messages)", log.file.path, node.counters["recorded"])

    node.on_shutdown(finish)
    return step


def main() -> int:
    return service_main("recorder", "Record every key of the robot to MCAP.", build, add_args)
