"""The run log: the decoded messages of one recording set, as the summary (`hexapod.metrics`)
and the figures (`hexapod report`) read it, and the matcher of each predicted foothold to the
landing of its swing (`landings`), which both use; `footings`, the planner's own account of
every landing (measured, declared flat or blind) and of every step it held, from control/feet
alone (so the same on the robot as in the sim)."""

from __future__ import annotations

import itertools
import math
import os
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shared import keys
from shared import messages as m
from shared.config import ConfigError, RobotConfig, config_from_text, load_config
from shared.geometry import body_fk, body_to_world
from shared.mcaplog import META_RUN_CONFIG, MSGPACK, Recording, decode_record


@dataclass
class RunLog:
    """The decoded bus messages of one recording (a set of files), by key suffix, in log
    order; each service's last status; each file's metadata, the first file's as `metadata`."""

    robot: str = ""
    by_key: dict[str, list[Any]] = field(default_factory=lambda: defaultdict(list))
    status: dict[str, m.ServiceStatus] = field(default_factory=dict)
    undecodable: int = 0
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    file_metadata: list[dict[str, dict[str, str]]] = field(default_factory=list)
    recording: Recording | None = None

    def get(self, suffix: str) -> list[Any]:
        return self.by_key.get(suffix, [])

    @property
    def t0(self) -> float:
        """Time zero of the figures: the first clock (hardware stamps are wall time)."""
        clocks = self.get("clock")
        if clocks:
            return float(clocks[0].stamp)
        return min((v[0].stamp for v in self.by_key.values() if v), default=0.0)

    def times(self, suffix: str) -> np.ndarray:
        """s since `t0` of each message of a key."""
        return np.array([msg.stamp - self.t0 for msg in self.get(suffix)])


def read_log(source: str | Path | Recording) -> RunLog:
    """Decode every bus message of a recording set, given as its first file (a crashed file
    is read up to its last chunk); raises mcaplog.LogError for a file that is no recording."""
    recording = source if isinstance(source, Recording) else Recording(source)
    files = recording.file_metadata()  # the summary reads every file's; figures the first's
    log = RunLog(metadata=files[0], file_metadata=files, recording=recording)
    for rec in recording.messages():
        if rec.message_encoding != MSGPACK or not rec.topic.startswith(keys.PREFIX + "/"):
            continue
        msg = decode_record(rec)
        if msg is None:
            log.undecodable += 1
        elif isinstance(msg, m.ServiceStatus):
            log.status[msg.service] = msg
        else:
            log.robot = rec.topic.split("/", 2)[1]
            log.by_key[rec.suffix].append(msg)
    return log


@dataclass(frozen=True)
class Landing:
    """A predicted foothold and where the foot of that swing came down."""

    step_index: int
    leg: int
    predicted: np.ndarray  # (2,) m, world xy (control/footholds, eqs. 6-10)
    touchdown: m.TruthTouchdown  # the leg's landing of that swing
    tip: np.ndarray  # (3,) m, world foot tip at the touchdown
    footing: str  # m.FOOTINGS name of that landing (`footings`), "" if control/feet has none


@dataclass
class Footings:
    """The planner's landings (swing leg id -> FOOTINGS name, by step index; a step tried
    again after a hold keeps its index: the landing is the last) and its held steps."""

    landed: dict[tuple[int, int], str] = field(default_factory=dict)  # (step, leg) -> name
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(m.FOOTINGS, 0))
    holds: int = 0  # steps not taken for a blind foothold
    kept: bool = False  # the log has the planner's account (an older planner's has none)


HOLDING = "holding"  # FootTargets.state of a held step (services.planner.planner.PlannerState)


def footings(log: RunLog) -> Footings:
    """Every landing as the planner published it: a leg in swing at one control/feet and not
    at the next is a landing of the step of the first, of the footing the second gives the
    leg (its stance now), unless the second's step index is lower (a hold put the swing back
    down before it went anywhere). A hold begins where the state turns "holding", or where a
    step tried again from a hold (its request stamped at that tick) is held again."""
    out = Footings()
    feet = [f for f in log.get("control/feet") if len(f.footing)]  # an older planner: none
    out.kept = bool(feet)
    asked = {fh.stamp for fh in log.get("control/footholds")}
    for a, b in itertools.pairwise(feet):
        if b.state == HOLDING:
            out.holds += a.state != HOLDING or b.stamp in asked
        if b.step_index < a.step_index:
            continue
        for i in np.flatnonzero(a.swing & ~b.swing):
            name = m.FOOTINGS[int(b.footing[i])]
            out.landed[(a.step_index, int(i) + 1)] = name
            out.counts[name] += 1
    return out


def landings(log: RunLog, cfg: RobotConfig) -> tuple[list[Landing], int]:
    """Each predicted foothold with its swing's landing: the leg's last touchdown after the
    prediction and before the leg's next one, the one after which the foot stayed down (a foot
    scuffing the ground as it lifts off, or bouncing, touches down before it); a swing that
    never came down borrows nothing from the next (such swings are counted, the second
    value). The foot's position there is
    its tip, the point the planner places (shared.geometry's FK point, the paper's "actual
    foot position from forward kinematics and the body pose", Fig. 9-10): FK of that tick's
    measured joints with the true body pose. truth/touchdown's own position is the foot
    sphere's centre, which sits up to r cos(tibia angle) = 4 mm behind the tip, towards the
    hip; its terrain_height is taken there, under the point of contact. A held step (the
    planner did not take it: `footings`) is no swing: its request is skipped, as is one
    tried again under the same step index."""
    by_leg: dict[int, list[tuple[float, m.Footholds, int]]] = defaultdict(list)
    for fh in log.get("control/footholds"):
        for i, leg in enumerate(fh.legs):
            by_leg[int(leg)].append((fh.stamp, fh, i))
    touchdowns: list[m.TruthTouchdown] = log.get("truth/touchdown")
    states = {s.stamp: s for s in log.get("truth/state")}
    joints = {j.stamp: j for j in log.get("sensors/joints")}
    account = footings(log)  # the planner's: which requests were swung
    landed = account.landed
    out, missed = [], 0
    for leg, swings in by_leg.items():
        ends = [t for t, _, _ in swings[1:]] + [math.inf]
        nexts = [fh.step_index for _, fh, _ in swings[1:]] + [None]
        for (t0, fh, i), t1, step in zip(swings, ends, nexts, strict=True):
            if step == fh.step_index or (account.kept and (fh.step_index, leg) not in landed):
                continue  # held
            td = next((x for x in reversed(touchdowns) if x.leg == leg and t0 < x.stamp < t1), None)
            if td is None:
                missed += t1 < math.inf  # the run may end during the last swing
                continue
            state, js = states.get(td.stamp), joints.get(td.stamp)
            if state is None or js is None:
                continue
            tips = body_to_world(state.position, state.rpy, body_fk(cfg, js.position))
            name = landed.get((fh.step_index, leg), "")
            out.append(Landing(fh.step_index, leg, fh.world_xy[i], td, tips[leg - 1], name))
    out.sort(key=lambda x: (x.touchdown.stamp, x.leg))
    return out, missed


def landing_error_mm(landing: Landing) -> float:
    """Horizontal distance of the landed tip from its predicted foothold (mm)."""
    return 1000 * float(np.hypot(*(landing.predicted - landing.tip[:2])))


def run_config(log: RunLog) -> RobotConfig:
    """The robot config the run was recorded with (`recorded_config` of its metadata)."""
    return recorded_config(log.metadata)


def recorded_config(metadata: dict[str, dict[str, str]]) -> RobotConfig:
    """The robot config in a log file's metadata (the default if it has none or an invalid
    one: said on stderr)."""
    text = metadata.get(META_RUN_CONFIG, {}).get("config_yaml")
    try:
        return (
            config_from_text(text, "the log's run config")
            if text
            else load_config(os.environ.get("HEXAPOD_CONFIG"))
        )
    except ConfigError as exc:
        print(f"hexapod: {exc}; using the default config", file=sys.stderr)
        return load_config(os.environ.get("HEXAPOD_CONFIG"))
