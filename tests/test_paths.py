"""The path measure (`hexapod paths`): FK of cmd/joints against the tilted control/feet."""

from __future__ import annotations

import numpy as np
import pytest

from hexapod.paths import path_errors
from hexapod.runlog import RunLog
from services.legs.core import LegController
from services.planner.planner import FootPlanner
from shared import messages as m
from shared.config import RobotConfig, load_config
from shared.geometry import neutral_feet

CFG = RobotConfig()


def log_of(feet: list[np.ndarray], joints: list[np.ndarray], roll: float = 0.0) -> RunLog:
    log = RunLog()
    for k, (f, q) in enumerate(zip(feet, joints, strict=True)):
        t = 0.02 * k
        log.by_key["control/feet"].append(
            m.FootTargets(stamp=t, tick=k, feet=f, swing=np.zeros(6, bool), body_pose=np.zeros(4),
                          phase=0.0, step_frequency_hz=0.5, step_index=0, state="walking")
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
    jump = [*feet[:4], base + np.array([0.0, 0.0, 0.07])]  # 66 mm in one tick: past the servo speed
    out = path_errors(
        log_of(jump, [*joints[:4], LegController(CFG).update(0.02, jump[4], None).joints]), CFG
    )
    assert out["path_error_mm"]["max"] > 50.0  # a servo tick covers at most ~10 mm of it


def test_the_previous_ticks_tilt_is_applied() -> None:
    legs = LegController(CFG)
    feet = [neutral_feet(CFG)] * 3
    tilts = [None, (0.02, 0.0), (0.02, 0.0)]  # the legs take the tilt published a tick before
    joints = [legs.update(0.02, f, t).joints for f, t in zip(feet, tilts, strict=True)]
    assert path_errors(log_of(feet, joints, roll=0.02), CFG)["path_error_mm"]["max"] < 1e-6
    assert path_errors(log_of(feet, joints, roll=0.0), CFG)["path_error_mm"]["max"] > 3.0


def walked_open_loop(cfg: RobotConfig, speed: float, crab_deg: float, duration_s: float) -> RunLog:
    """The planner's targets of a constant walk from standing (flat ground, level body) and the
    legs' joint commands for them, as a log of control/feet, cmd/joints and control/tilt."""
    planner, legs, dt = FootPlanner(cfg), LegController(cfg), cfg.control_period_s
    cmd = m.MotionCommand(stamp=0.0, speed=speed, crab=np.radians(crab_deg), yaw_rate=0.0)
    fix = m.LpsFix(stamp=0.0, position=np.array([0.0, 0.0, cfg.gait.body_height_m]), valid=True)
    imu = m.Imu(stamp=0.0, roll=0.0, pitch=0.0, yaw=0.0, gyro=np.zeros(3), accel=np.zeros(3))
    log = RunLog()
    for k in range(round(duration_s / dt)):
        planner.advance(k * dt, dt, cmd, fix if k == 0 else None, imu if k == 0 else None, None)
        targets = planner.targets(k * dt, k)
        log.by_key["control/feet"].append(targets)
        q = legs.update(dt, targets.feet, None).joints
        log.by_key["cmd/joints"].append(m.JointCommand(stamp=targets.stamp, tick=k, position=q))
    return log


# Issue 11: at every speed the gait allows, walking straight and crabbing 90 deg, the feet stay
# within 5 mm of their planned paths: the default robot at its cap (its tibia keeps clear of the
# fold). The PhantomX-like robot's tibia folds to its -150 deg limit near the hip there: its
# known 6-8 mm (`hexapod paths` of sim runs: 6.26 straight, 7.5 crab 90) is held, not met.
PATH_BOUNDS_MM = [("config/robot.yaml", 5.0), ("config/phantomx.yaml", 8.0)]


@pytest.mark.parametrize(("robot", "bound_mm"), PATH_BOUNDS_MM)
@pytest.mark.parametrize("crab_deg", [0.0, 90.0])
def test_feet_stay_on_their_paths_at_the_speed_cap(
    robot: str, bound_mm: float, crab_deg: float
) -> None:
    cfg = load_config(robot)
    speeds = (cfg.gait.max_speed_mps / 2, cfg.gait.max_speed_mps)  # m/s: shrunk steps, the cap
    for speed in speeds:
        out = path_errors(walked_open_loop(cfg, speed, crab_deg, 6.0), cfg)
        assert out["ticks"] > 250 and out["path_error_mm"]["max"] < bound_mm, (speed, out)
