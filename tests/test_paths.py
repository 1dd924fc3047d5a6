"""The path measure (`hexapod paths`): FK of cmd/joints against the tilted control/feet."""

from __future__ import annotations

import numpy as np

from hexapod.paths import path_errors
from hexapod.runlog import RunLog
from services.legs.core import LegController
from shared import messages as m
from shared.config import RobotConfig
from shared.geometry import neutral_feet

CFG = RobotConfig()


def log_of(feet: list[np.ndarray], joints: list[np.ndarray], roll: float = 0.0) -> RunLog:
    log = RunLog()
    for k, (f, q) in enumerate(zip(feet, joints, strict=True)):
        t = 0.02 * k
        log.by_key["control/feet"].append(
            m.FootTargets(stamp=t, tick=k, feet=f, swing=np.zeros(6, bool), body_pose=np.zeros(4),
                          phase=0.0, step_frequency_hz=0.5, step_index=0, state="walking",
                          footing=np.zeros(6, np.uint8))
        )  # fmt: skip
        log.by_key["cmd/joints"].append(m.JointCommand(stamp=t, tick=k, position=q))
        log.by_key["control/tilt"].append(m.TiltCommand(stamp=t, roll=roll, pitch=0.0, state=""))
    return log


def test_legs_on_their_paths_measure_zero_and_a_jump_its_size() -> None:
    legs = LegController(CFG)
    base = neutral_feet(CFG)
    feet = [base + np.array([0.0, 0.0, 0.001 * k]) for k in range(5)]
    joints = [legs.update(0.02, f, None).joints for f in feet]
    assert path_errors(log_of(feet, joints), CFG)["path_error_mm"]["max"] < 1e-6
    jump = [*feet[:4], base + np.array([0.0, 0.0, 0.05])]  # 46 mm in one tick: past the servo speed
    out = path_errors(
        log_of(jump, [*joints[:4], LegController(CFG).update(0.02, jump[4], None).joints]), CFG
    )
    assert out["path_error_mm"]["max"] > 40.0


def test_the_previous_ticks_tilt_is_applied() -> None:
    legs = LegController(CFG)
    feet = [neutral_feet(CFG)] * 3
    tilts = [None, (0.02, 0.0), (0.02, 0.0)]  # the legs take the tilt published a tick before
    joints = [legs.update(0.02, f, t).joints for f, t in zip(feet, tilts, strict=True)]
    assert path_errors(log_of(feet, joints, roll=0.02), CFG)["path_error_mm"]["max"] < 1e-6
    assert path_errors(log_of(feet, joints, roll=0.0), CFG)["path_error_mm"]["max"] > 3.0
