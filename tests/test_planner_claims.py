"""The figures the planner's docs state (services/planner/README.md, docs/decisions.md),
checked against the real cores with config/phantomx.yaml."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import ROOT
from numpy.polynomial import polynomial as P
from test_planner_sim import constant, simulate

from services.planner import gait, heights, stride, swing
from services.planner.estimator import INITIAL_AVERAGE_S, StandingFixes
from services.planner.plane import rot2
from services.planner.reach import REACH_MARGIN_M, ReachCeiling
from shared.config import load_config
from shared.geometry import neutral_feet
from shared.messages import LpsFix

# The figures these docs state were measured on the PhantomX-like robot (config/phantomx.yaml,
# the default until issue 13): they are checked on it.
CFG = load_config(ROOT / "config" / "phantomx.yaml")
G = CFG.gait
CEILING = ReachCeiling.of(CFG)
FRONT = (0, 5)  # indices of legs 1 and 6
RAMP_DEG = 10.0


def ramp_support_z() -> np.ndarray:
    """(6,) support heights (m) of the neutral stance on a RAMP_DEG ramp, about their mean."""
    x = neutral_feet(CFG)[:, 0]
    return (x - x.mean()) * math.tan(math.radians(RAMP_DEG))


def apex_headroom(body_z: float, support_z: np.ndarray) -> np.ndarray:
    """(6,) m under the ceiling of each leg's swing apex at its neutral point."""
    apex = neutral_feet(CFG)
    apex[:, 2] = support_z + G.step_height_m - body_z
    return np.array([CEILING.headroom(leg, apex[leg - 1 : leg])[0] for leg in range(1, 7)])


def test_front_feet_on_a_10_deg_ramp_stand_37_mm_over_the_mean() -> None:
    assert ramp_support_z()[list(FRONT)] == pytest.approx(0.037, abs=0.001)


def test_on_a_ramp_the_mean_rule_alone_puts_front_apexes_19_mm_past_the_ceiling() -> None:
    z = ramp_support_z()
    mean_only = apex_headroom(float(np.mean(z)) + G.body_height_m, z)
    assert mean_only[list(FRONT)] == pytest.approx(-0.019, abs=0.001)
    room = CEILING.apex_room(neutral_feet(CFG), G.step_height_m)
    both = apex_headroom(heights.body_height_target(z, G, room), z)
    assert np.all(both >= REACH_MARGIN_M - 1e-9)


def test_on_flat_ground_the_mid_stride_apex_keeps_18_mm() -> None:
    assert apex_headroom(G.body_height_m, np.zeros(6)) == pytest.approx(np.full(6, 0.018))


def test_flat_walking_passes_the_ceiling_by_at_most_4_mm() -> None:
    """At the ends of a stride (not its middle, where apex_room looks) a flat swing at 0.1 m/s
    goes 3.6 mm past the ceiling (leg 3, tibia at -152.8 deg); the legs clamp it."""
    trace, _ = simulate(constant(0.1, 0.0, until=4.0), 5.0)
    worst = min(
        CEILING.headroom(int(leg) + 1, out.feet[leg : leg + 1])[0]
        for out in trace.out
        for leg in np.flatnonzero(out.swing)
    )
    assert -0.004 < worst < -0.003


def ceiling_rise(r: np.ndarray, **limits: float) -> np.ndarray:
    """(n,) m the ceiling rises at `r` (m from the hip) with the joint limits changed."""
    joints = dataclasses.replace(CFG.joints, **limits)
    other = ReachCeiling.of(dataclasses.replace(CFG, joints=joints))
    return np.interp(r, other.r, other.z) - np.interp(r, CEILING.r, CEILING.z)


def test_the_ceiling_is_the_tibia_fold_near_the_hip_and_the_femur_lift_mid_stride() -> None:
    """README "Reach ceiling": -150 deg of tibia fold bounds it up to r = 0.11 m, +90 deg of
    femur lift from 0.13 m (the neutral point, gait.foot_reach_m) to 0.15 m."""
    assert (CFG.joints.tibia_min_deg, CFG.joints.femur_max_deg) == (-150.0, 90.0)
    near, mid = np.array([0.09, 0.10, 0.11]), np.array([0.13, 0.14, 0.15])
    assert np.all(ceiling_rise(near, tibia_min_deg=-170.0) >= 0.004)
    assert np.all(ceiling_rise(mid, tibia_min_deg=-170.0) == 0.0)
    assert np.all(ceiling_rise(mid, femur_max_deg=110.0) >= 0.01)
    assert np.all(ceiling_rise(near, femur_max_deg=110.0) == 0.0)


def test_default_clamp_f_min_is_half_a_hertz_the_full_step_from_a_tenth_m_per_s() -> None:
    assert gait.min_frequency(G) == pytest.approx(0.5)
    assert gait.step_frequency(0.1, G) == pytest.approx((0.5, G.step_size_m))
    assert gait.step_frequency(0.09, G)[1] < G.step_size_m


def test_one_tick_at_a_tenth_m_per_s_is_2_mm() -> None:
    d = stride.body_displacement(np.array([0.1, 0.0]), 0.0, CFG.control_period_s)
    assert float(np.linalg.norm(d)) == pytest.approx(0.002)


def test_initial_average_takes_5_fixes_at_the_lps_rate() -> None:
    fixes = StandingFixes(INITIAL_AVERAGE_S)
    period = 1.0 / CFG.timing.lps_rate_hz
    done = [fixes.add(LpsFix(k * period, np.zeros(3), True)) for k in range(6)]
    assert done.index(True) + 1 == 5


@pytest.mark.parametrize("omega", [1e-2, -1e-2])
def test_series_and_closed_form_meet_at_the_threshold(omega: float) -> None:
    """Below _SERIES_BELOW the Taylor series is used; its truncation error (~theta^4 / 120,
    1e-18) is under float rounding, so the two branches join to rounding: D(dt) one side
    equals D on the other less its derivative R(omega dt) v times the dt gap."""
    dt, eps = stride._SERIES_BELOW / abs(omega), 1e-9
    v = np.array([0.1, 0.05])
    below = stride.body_displacement(v, omega, dt * (1.0 - eps))
    above = stride.body_displacement(v, omega, dt * (1.0 + eps))
    slope = rot2(omega * dt) @ v
    np.testing.assert_allclose(below, above - slope * 2.0 * eps * dt, rtol=1e-13)


def test_mid_acceleration_is_minus_24_times_the_mid_offset() -> None:
    """README: q = a + (b - a) g + (m - (a + b)/2) h with g''(1/2) = 0, h''(1/2) = -24."""
    a, m, b = 0.0, 0.07, 0.02
    q = swing.swing_coefficients(np.array([a]), np.array([m]), np.array([b]))[:, 0]
    assert P.polyval(0.5, P.polyder(q, 2)) == pytest.approx(-24.0 * (m - 0.5 * (a + b)))
    assert P.polyval(0.5, P.polyder(swing.G, 2)) == pytest.approx(0.0, abs=1e-12)
