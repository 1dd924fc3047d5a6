"""Stride points (eqs. 2-4) in our frame, and the support motion including turning."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.planner.stride import body_displacement, stride_points, support_motion
from shared.config import RobotConfig
from shared.geometry import neutral_feet

CFG = RobotConfig()
S = CFG.gait.step_size_m
NEUTRAL = neutral_feet(CFG)[:, :2]


def paper_start_point(r_d: float, alpha: float, s_s: float, psi: float) -> np.ndarray:
    """Eq. 2 as printed (x, y = -R_d sin(alpha) - (S_s/2) sin(psi)), in the paper's frame."""
    return np.array(
        [
            r_d * math.cos(alpha) + s_s / 2 * math.cos(psi),
            -r_d * math.sin(alpha) - s_s / 2 * math.sin(psi),
        ]
    )


def paper_end_point(r_d: float, alpha: float, s_s: float, psi: float) -> np.ndarray:
    """Eq. 4 as printed."""
    return np.array(
        [
            r_d * math.cos(alpha) - s_s / 2 * math.cos(psi),
            -r_d * math.sin(alpha) + s_s / 2 * math.sin(psi),
        ]
    )


def straight(speed: float, crab: float) -> np.ndarray:
    return speed * np.array([math.cos(crab), math.sin(crab)])


@pytest.mark.parametrize("crab_deg", [0.0, 30.0, 90.0, -45.0, 180.0])
def test_stride_points_are_eqs_2_to_4_in_our_frame(crab_deg: float) -> None:
    """The printed equations take clockwise angles; their minus signs turn them into our
    y-left frame as they stand. Eq. 2's start is our touchdown (support start), eq. 4's end
    our lift-off (support end)."""
    speed, crab = 0.1, math.radians(crab_deg)
    touchdown, lift_off = stride_points(NEUTRAL, straight(speed, crab), 0.0, S / speed)
    for i, (x, y) in enumerate(NEUTRAL):
        r_d, alpha = math.hypot(x, y), -math.atan2(y, x)  # clockwise from +x
        psi = -crab  # clockwise too
        assert touchdown[i] == pytest.approx(paper_start_point(r_d, alpha, S, psi))
        assert lift_off[i] == pytest.approx(paper_end_point(r_d, alpha, S, psi))


@pytest.mark.parametrize("crab_deg", [0.0, 30.0, 90.0])
def test_support_feet_move_opposite_the_walking_direction(crab_deg: float) -> None:
    crab = math.radians(crab_deg)
    d = np.array([math.cos(crab), math.sin(crab)])
    touchdown, lift_off = stride_points(NEUTRAL, straight(0.1, crab), 0.0, S / 0.1)
    assert touchdown - NEUTRAL == pytest.approx(np.tile(S / 2 * d, (6, 1)))
    assert lift_off - NEUTRAL == pytest.approx(np.tile(-S / 2 * d, (6, 1)))
    moved = support_motion(NEUTRAL, straight(0.1, crab), 0.0, 0.5)
    assert moved - NEUTRAL == pytest.approx(np.tile(-0.05 * d, (6, 1)))


def test_turning_left_moves_support_feet_clockwise() -> None:
    omega, t = math.radians(20.0), 0.5
    moved = support_motion(NEUTRAL, np.zeros(2), omega, t)
    turned = np.arctan2(moved[:, 1], moved[:, 0]) - np.arctan2(NEUTRAL[:, 1], NEUTRAL[:, 0])
    assert np.mod(turned + np.pi, 2 * np.pi) - np.pi == pytest.approx(np.full(6, -omega * t))
    assert np.linalg.norm(moved, axis=1) == pytest.approx(np.linalg.norm(NEUTRAL, axis=1))


def rk4_support(points: np.ndarray, v: np.ndarray, omega: float, t: float, n: int) -> np.ndarray:
    """dp/dt = -(v + omega x p) by many small RK4 steps (an independent check)."""
    h = t / n

    def rate(p: np.ndarray) -> np.ndarray:
        return -(v + omega * np.column_stack([-p[:, 1], p[:, 0]]))

    p = points.copy()
    for _ in range(n):
        k1 = rate(p)
        k2 = rate(p + 0.5 * h * k1)
        k3 = rate(p + 0.5 * h * k2)
        k4 = rate(p + h * k3)
        p = p + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return p


vel = st.floats(-0.3, 0.3)
rate = st.floats(-1.0, 1.0)
duration = st.floats(0.05, 1.5)


@settings(max_examples=40, deadline=None)
@given(vx=vel, vy=vel, omega=rate, t=duration)
def test_support_motion_solves_the_support_ode(
    vx: float, vy: float, omega: float, t: float
) -> None:
    v = np.array([vx, vy])
    exact = support_motion(NEUTRAL, v, omega, t)
    assert exact == pytest.approx(rk4_support(NEUTRAL, v, omega, t, 200), abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(vx=vel, vy=vel, omega=rate, t=duration, split=st.floats(0.0, 1.0))
def test_support_motion_is_rigid_and_composes(
    vx: float, vy: float, omega: float, t: float, split: float
) -> None:
    v = np.array([vx, vy])
    once = support_motion(NEUTRAL, v, omega, t)
    twice = support_motion(support_motion(NEUTRAL, v, omega, split * t), v, omega, (1 - split) * t)
    assert twice == pytest.approx(once, abs=1e-12)
    d0 = np.linalg.norm(NEUTRAL[:, None] - NEUTRAL[None], axis=2)
    d1 = np.linalg.norm(once[:, None] - once[None], axis=2)
    assert d1 == pytest.approx(d0, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(vx=vel, vy=vel, omega=rate, t=duration)
def test_touchdown_passes_neutral_at_mid_support(
    vx: float, vy: float, omega: float, t: float
) -> None:
    v = np.array([vx, vy])
    touchdown, lift_off = stride_points(NEUTRAL, v, omega, t)
    assert support_motion(touchdown, v, omega, t / 2) == pytest.approx(NEUTRAL, abs=1e-12)
    assert support_motion(touchdown, v, omega, t) == pytest.approx(lift_off, abs=1e-12)


@pytest.mark.parametrize("omega", [0.0, 2.2e-313, 1e-300, 1e-12, 1e-9])
def test_body_displacement_tends_to_the_straight_line(omega: float) -> None:
    """No cancellation or lost bits at tiny turn rates: the arc's sagitta is v omega dt^2/2."""
    v = np.array([0.1, 0.02])
    d = body_displacement(v, omega, 1.0)
    sagitta = 0.5 * omega * np.array([-v[1], v[0]])
    assert d == pytest.approx(v + sagitta, rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("omega", [-0.3, 1e-5, 0.99e-4, 1.01e-4, 1e-3, 2.0])
def test_body_displacement_is_the_integral_of_the_turning_velocity(omega: float) -> None:
    """integral_0^dt R(omega t) v dt by Simpson's rule (an independent check, both branches)."""
    v, dt, n = np.array([0.1, 0.02]), 0.8, 2000
    t = np.linspace(0.0, dt, n + 1)
    rotated = np.column_stack(
        [
            np.cos(omega * t) * v[0] - np.sin(omega * t) * v[1],
            np.sin(omega * t) * v[0] + np.cos(omega * t) * v[1],
        ]
    )
    w = np.ones(n + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    assert body_displacement(v, omega, dt) == pytest.approx(w @ rotated * dt / (3 * n), abs=1e-13)


def test_body_displacement_on_a_quarter_circle() -> None:
    # a quarter circle at radius |v| / omega
    q = body_displacement(np.array([0.1, 0.0]), math.pi / 2, 1.0)
    r = 0.1 / (math.pi / 2)
    assert q == pytest.approx([r, r])
