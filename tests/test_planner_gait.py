"""Gait timing (eq. 1): tripods, step frequency from speed, clamps, command limits, ramp."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.planner import gait
from services.planner.planner import Params, TickInputs, TwistTick, frequency, ramped
from shared.config import RobotConfig
from shared.geometry import TRIPOD_A, TRIPOD_B, neutral_feet

CFG = RobotConfig()
G = CFG.gait
FEET = neutral_feet(CFG)[:, :2]


@pytest.mark.parametrize(
    ("step", "swing", "support"),
    [
        (1, TRIPOD_A, TRIPOD_B),
        (2, TRIPOD_B, TRIPOD_A),
        (3, TRIPOD_A, TRIPOD_B),
        (8, TRIPOD_B, TRIPOD_A),
    ],
)
def test_tripods_alternate(step: int, swing: tuple, support: tuple) -> None:
    assert gait.swing_tripod(step) == swing
    assert gait.support_tripod(step) == support
    assert set(swing) | set(support) == set(range(1, 7))


@pytest.mark.parametrize("speed", [0.1, 0.11, 0.12])
def test_frequency_from_speed_is_eq1(speed: float) -> None:
    """Unclamped: full step size and v = S_s / (beta T_stride)."""
    f, step = gait.step_frequency(speed, G)
    assert gait.min_frequency(G) <= f <= G.max_step_frequency_hz
    assert step == pytest.approx(G.step_size_m)
    assert speed == pytest.approx(step / (gait.DUTY_FACTOR * (1.0 / f)))


@pytest.mark.parametrize("speed", [0.0, 0.01, 0.05])
def test_slow_speeds_keep_min_frequency_and_shrink_the_step(speed: float) -> None:
    f, step = gait.step_frequency(speed, G)
    assert f == pytest.approx(gait.min_frequency(G))
    assert step < G.step_size_m
    assert step == pytest.approx(speed / (2.0 * f))  # eq. 1 with the shorter step


def test_frequency_never_exceeds_max() -> None:
    f, _ = gait.step_frequency(10.0, G)
    assert f == G.max_step_frequency_hz


@pytest.mark.parametrize(
    ("speed", "crab_deg", "yaw_dps"), [(0.25, 0.0, 30.0), (0.25, 90.0, -30.0), (0.2, 45.0, 30.0)]
)
def test_twist_beyond_max_frequency_is_scaled_not_the_step_grown(
    speed: float, crab_deg: float, yaw_dps: float
) -> None:
    twist = gait.limited_twist(speed, math.radians(crab_deg), math.radians(yaw_dps), G)
    assert np.max(gait.foot_speeds(twist, FEET)) > 2 * G.max_step_frequency_hz * G.step_size_m
    capped = gait.reachable_twist(twist, FEET, G)
    f, step = gait.step_frequency(float(np.max(gait.foot_speeds(capped, FEET))), G)
    assert f == pytest.approx(G.max_step_frequency_hz)
    assert step == pytest.approx(G.step_size_m)
    cross = capped[0] * twist[1] - capped[1] * twist[0]
    assert cross == pytest.approx(0.0, abs=1e-12)  # same direction
    assert capped[2] * np.linalg.norm(twist[:2]) == pytest.approx(
        twist[2] * np.linalg.norm(capped[:2])
    )  # same turn ratio


def test_slow_twist_is_not_scaled() -> None:
    twist = gait.limited_twist(0.08, 0.3, 0.1, G)
    assert np.array_equal(gait.reachable_twist(twist, FEET, G), twist)


def test_turning_in_place_sets_the_frequency_from_the_outer_foot() -> None:
    omega = math.radians(20.0)
    speeds = gait.foot_speeds(np.array([0.0, 0.0, omega]), FEET)
    assert speeds == pytest.approx(omega * np.linalg.norm(FEET, axis=1))
    f, step = gait.step_frequency(float(speeds.max()), G)
    assert f > 0 and step <= G.step_size_m


@pytest.mark.parametrize(
    ("speed", "crab_deg", "yaw_dps", "want_speed", "want_yaw_dps"),
    [
        (0.1, 30.0, 10.0, 0.1, 10.0),
        (1.0, 0.0, 0.0, G.max_speed_mps, 0.0),
        (-1.0, 90.0, 0.0, -G.max_speed_mps, 0.0),
        (0.0, 0.0, 100.0, 0.0, G.max_yaw_rate_dps),
        (0.0, 0.0, -100.0, 0.0, -G.max_yaw_rate_dps),
    ],
)
def test_command_limits(
    speed: float, crab_deg: float, yaw_dps: float, want_speed: float, want_yaw_dps: float
) -> None:
    crab = math.radians(crab_deg)
    twist = gait.limited_twist(speed, crab, math.radians(yaw_dps), G)
    assert twist[:2] == pytest.approx(want_speed * np.array([math.cos(crab), math.sin(crab)]))
    assert twist[2] == pytest.approx(math.radians(want_yaw_dps))


def test_ramp_is_rate_limited_and_reaches_the_target() -> None:
    dt, accel, yaw_accel = 0.02, G.accel_mps2, 0.5
    target = np.array([0.1, 0.05, 0.3])
    twist, history = np.zeros(3), []
    for _ in range(200):
        new = gait.ramp_twist(twist, target, dt, accel, yaw_accel)
        history.append((np.linalg.norm(new[:2] - twist[:2]), abs(new[2] - twist[2])))
        twist = new
    dv, dw = np.array(history).T
    assert dv.max() <= accel * dt + 1e-12
    assert dw.max() <= yaw_accel * dt + 1e-12
    assert np.array_equal(twist, target)
    ticks_to_speed = np.linalg.norm(target[:2]) / (accel * dt)
    assert np.count_nonzero(dv) == math.ceil(ticks_to_speed - 1e-9)


def test_ramp_turns_the_velocity_vector_smoothly() -> None:
    """A crab change from 0 to 90 deg is ramped as a vector: never a jump."""
    dt = 0.02
    twist = np.array([0.1, 0.0, 0.0])
    target = np.array([0.0, 0.1, 0.0])
    new = gait.ramp_twist(twist, target, dt, G.accel_mps2, 1.0)
    assert np.linalg.norm(new[:2] - twist[:2]) == pytest.approx(G.accel_mps2 * dt)


def test_yaw_acceleration_limits_the_outer_foot_to_accel() -> None:
    alpha = gait.yaw_acceleration(G.accel_mps2, FEET)
    assert alpha * np.max(np.linalg.norm(FEET, axis=1)) == pytest.approx(G.accel_mps2)


@pytest.mark.parametrize("dt", [-1.0, math.nan, math.inf, -math.inf])
def test_ramp_twist_with_a_bad_dt_keeps_the_twist(dt: float) -> None:
    """Defect 1: `period_s = -1` crashed the planner here (a negative step over a zero
    velocity change divided by zero)."""
    twist = np.array([0.05, 0.0, 0.1])
    for target in (twist.copy(), np.array([0.1, 0.0, 0.0])):
        new = gait.ramp_twist(twist, target, dt, G.accel_mps2, 1.0)
        np.testing.assert_array_equal(new, twist)


def test_twist_tick_is_the_ramp_and_frequency_of_its_exact_inputs() -> None:
    p = Params.of(CFG)
    tick, twist = TwistTick(), np.array([0.1, 0.0, 0.0])
    for target in ([0.1, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, -0.0, 0.0], [0.05, 0.02, 0.1]):
        inputs = TickInputs(0.0, CFG.control_period_s, np.array(target), (0.0, 0.0))
        expected = ramped(twist, inputs.target, inputs.dt, p)
        got, f = tick.next(twist, inputs, p)
        assert got.tobytes() == expected.tobytes()  # a -0.0 target is not taken for 0.0
        assert f == frequency(expected, p)
