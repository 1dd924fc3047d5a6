"""Body tilt controller core (sec. 3.4): PI, saturation, deadband, anti-windup, stale IMU.

Closed-loop tests use the plant the controller is designed for: the legs realise the command
relative to the feet, and the IMU of tick k sees the command of tick k - 1, so
    body attitude(k) = terrain slope(k) + command(k - 1).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from services.tilt.core import TiltController, TiltState, apply_deadband, pi_step
from shared.config import RobotConfig, TiltGains

CFG = RobotConfig()
GAINS = CFG.tilt
DT = CFG.control_period_s
MAX = math.radians(GAINS.max_deg)
DEADBAND = math.radians(GAINS.deadband_deg)
LEVEL = np.zeros(2)


def controller(gains: TiltGains = GAINS, desired: np.ndarray = LEVEL) -> TiltController:
    return TiltController(gains, desired, max_dt_s=CFG.timing.max_age_imu_s)


def closed_loop(slopes_deg: list[tuple[float, float]], ctrl: TiltController) -> np.ndarray:
    """Body attitude (deg) per tick k = 0, 1, ... (bus time k * DT) under the plant above."""
    command, body = np.zeros(2), []
    for k, slope in enumerate(slopes_deg):
        attitude = np.radians(slope) + command
        body.append(attitude)
        command = ctrl.update(k * DT, tuple(attitude)).command
    return np.degrees(body)


def last_command(ctrl: TiltController, t: float) -> np.ndarray:
    """The command in force, read with a stale tick (which holds it) at bus time t."""
    return ctrl.update(t, None).command


@pytest.mark.parametrize(
    "slope_deg", [(8.0, -5.0), (-12.0, 0.0), (0.0, 10.0), (3.0, 3.0), (-14.0, -14.0)]
)
def test_tilt_integral_levels_the_body_on_a_constant_slope(slope_deg) -> None:
    body = closed_loop([slope_deg] * 400, controller())  # 8 s
    # Level to within the deadband: the errors the controller ignores by design.
    assert np.all(np.abs(body[-1]) <= GAINS.deadband_deg + 0.01)
    assert np.all(np.abs(body[-50:]) <= GAINS.deadband_deg + 0.05)


def test_tilt_levels_the_body_at_a_desired_attitude() -> None:
    desired = np.radians([2.0, -3.0])
    body = closed_loop([(6.0, 4.0)] * 400, controller(desired=desired))
    np.testing.assert_allclose(body[-1], [2.0, -3.0], atol=GAINS.deadband_deg + 0.01)


def test_tilt_command_saturates_on_a_slope_beyond_reach() -> None:
    ctrl = controller()
    body = closed_loop([(25.0, -30.0)] * 300, ctrl)
    np.testing.assert_allclose(last_command(ctrl, 300 * DT), [-MAX, MAX], atol=1e-12)
    np.testing.assert_allclose(body[-1], [25.0 - GAINS.max_deg, -30.0 + GAINS.max_deg], atol=1e-9)


def test_tilt_does_not_wind_up_during_a_long_saturated_error() -> None:
    # 10 s on a slope the legs cannot compensate (saturated), then flat ground again.
    ctrl = controller()
    after = closed_loop([(25.0, -25.0)] * 500 + [(0.0, 0.0)] * 250, ctrl)[500:]
    # The body starts tilted the other way by the saturated command, and returns to level
    # without overshooting past it (a wound-up integrator would hold the command at the limit
    # for tens of seconds).
    assert np.all(after[:, 0] <= GAINS.deadband_deg) and np.all(after[:, 1] >= -GAINS.deadband_deg)
    assert np.all(np.abs(after[150:]) < 1.0)  # within 1 deg after 3 s


def test_tilt_integrator_never_exceeds_the_saturation() -> None:
    integral = np.zeros(2)
    for _ in range(1000):
        command, integral = pi_step(integral, np.array([1.0, -1.0]), DT, GAINS)
        assert np.all(np.abs(integral) <= MAX) and np.all(np.abs(command) <= MAX)
    np.testing.assert_allclose(command, [MAX, -MAX])
    # The error turns: the command leaves the limit on the very next step.
    command, _ = pi_step(integral, np.array([-0.01, 0.01]), DT, GAINS)
    assert abs(command[0]) < MAX and abs(command[1]) < MAX


def test_tilt_saturation_on_one_axis_leaves_the_other_alone() -> None:
    # roll beyond reach, pitch within it: roll saturates, pitch still levels
    ctrl = controller()
    body = closed_loop([(GAINS.max_deg + 10.0, 6.0)] * 400, ctrl)
    command = last_command(ctrl, 400 * DT)
    assert command[0] == pytest.approx(-MAX)
    assert abs(body[-1, 1]) <= GAINS.deadband_deg + 0.01


def test_tilt_integrator_is_held_not_unwound_while_the_p_term_saturates() -> None:
    # A large error whose P term alone reaches the limit: the integrator neither grows
    # (windup) nor is pushed back (it keeps what it had learned), per axis.
    integral = np.array([0.5, -0.5]) * MAX
    error = np.array([1.2, -1.2]) * MAX / GAINS.kp  # kp e beyond the limit
    command, held = pi_step(integral, error, DT, GAINS)
    np.testing.assert_allclose(command, [MAX, -MAX])
    np.testing.assert_array_equal(held, integral)
    # a smaller error, with room below the limit: it integrates, but only up to the limit
    small = np.array([0.2, -0.2]) * MAX / GAINS.kp
    _, grown = pi_step(integral, small, 10.0, GAINS)
    np.testing.assert_allclose(
        np.abs(grown), MAX - GAINS.kp * np.abs(apply_deadband(small, DEADBAND))
    )


# (error deg, deadbanded error deg)
DEADBAND_CASES = [
    (0.0, 0.0),
    (GAINS.deadband_deg * 0.99, 0.0),
    (-GAINS.deadband_deg * 0.5, 0.0),
    (GAINS.deadband_deg + 1.0, 1.0),
    (-GAINS.deadband_deg - 2.0, -2.0),
]


@pytest.mark.parametrize(("error_deg", "expected_deg"), DEADBAND_CASES)
def test_tilt_deadband_ignores_small_errors_without_a_jump(error_deg, expected_deg) -> None:
    out = apply_deadband(np.radians([error_deg]), DEADBAND)
    np.testing.assert_allclose(np.degrees(out), [expected_deg], atol=1e-12)


def test_tilt_error_within_the_deadband_leaves_the_command_alone() -> None:
    ctrl = controller()
    for k in range(200):
        out = ctrl.update(k * DT, tuple(np.radians([0.9, -0.9]) * GAINS.deadband_deg))
        np.testing.assert_array_equal(out.command, LEVEL)


def test_tilt_proportional_gain_is_in_rad_per_rad() -> None:
    no_integral = dataclasses.replace(GAINS, ki=0.0)
    out = controller(no_integral).update(0.0, (math.radians(5.0), 0.0))
    assert out.command[0] == pytest.approx(-GAINS.kp * math.radians(5.0 - GAINS.deadband_deg))


def test_tilt_waits_with_zero_until_the_first_imu() -> None:
    ctrl = controller()
    for k in range(10):
        out = ctrl.update(k * DT, None)
        assert out.state is TiltState.WAITING
        np.testing.assert_array_equal(out.command, LEVEL)


def test_tilt_stale_imu_holds_then_eases_to_zero_at_the_configured_rate() -> None:
    ctrl = controller()
    closed_loop([(-8.0, 6.0)] * 400, ctrl)
    t_lost = 399 * DT  # the last tick with a fresh IMU
    held = np.degrees(last_command(ctrl, 400 * DT))
    assert np.all(np.abs(held) > 5.0)
    states = []
    for k in range(400, 400 + int((GAINS.stale_hold_s + 2.5) / DT)):
        t = k * DT
        out = ctrl.update(t, None)
        states.append(out.state)
        easing_for = max(t - t_lost - GAINS.stale_hold_s, 0.0)
        expected = np.sign(held) * np.maximum(np.abs(held) - GAINS.ease_rate_dps * easing_for, 0)
        np.testing.assert_allclose(np.degrees(out.command), expected, atol=1e-9)
        if t - t_lost <= GAINS.stale_hold_s:
            assert out.state is TiltState.HOLDING
        elif np.any(out.command):
            assert out.state is TiltState.EASING
        else:
            assert out.state is TiltState.DISABLED
    assert TiltState.EASING in states and states[-1] is TiltState.DISABLED


def test_tilt_resumes_from_the_eased_command_when_the_imu_returns() -> None:
    ctrl = controller()
    closed_loop([(-8.0, 6.0)] * 400, ctrl)
    held = last_command(ctrl, 400 * DT)
    for k in range(401, 430):  # 0.6 s stale: past the hold, easing
        eased = ctrl.update(k * DT, None)
    assert eased.state is TiltState.EASING
    eased_by = np.abs(held - eased.command)
    assert np.all(eased_by > math.radians(0.3))
    out = ctrl.update(430 * DT, tuple(np.radians([-8.0, 6.0]) + eased.command))
    assert out.state is TiltState.ACTIVE
    # The PI goes on from the eased command (a restart from zero would jump ~8 deg): it reacts
    # to the error the easing made, by one PI step on it (kp + ki dt), towards the held command.
    moved = out.command - eased.command
    assert np.all(np.sign(moved) == np.sign(held - eased.command))
    assert np.all(np.abs(moved) <= (GAINS.kp + GAINS.ki * DT) * eased_by + 1e-9)
