"""The figures the legs, tilt and guidance docs state (services/{legs,tilt,guidance}/README.md,
docs/decisions.md), checked against the real cores with config/phantomx.yaml."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import ROOT

from services.guidance.core import AT_WAYPOINT_M, PositionFilter
from services.legs.core import tilt_feet
from shared.config import load_config
from shared.geometry import neutral_feet, rot_rpy

# The figures these docs state were measured on the PhantomX-like robot (config/phantomx.yaml,
# the default until issue 13): they are checked on it.
CFG = load_config(ROOT / "config" / "phantomx.yaml")


def test_a_rotation_would_move_the_feet_14_mm_sideways_at_8_deg_the_offsets_do_not() -> None:
    """legs README: z sin(8 deg) = 13.9 mm at 0.1 m body height (the middle feet, x = 0, under
    pitch), 12-16 mm with the second-order x (1 - cos) term; tilt_feet keeps x, y."""
    feet = neutral_feet(CFG)
    assert np.allclose(feet[:, 2], -CFG.gait.body_height_m)
    angle = math.radians(8.0)
    for roll, pitch, axis in ((0.0, angle, 0), (angle, 0.0, 1)):
        moved = np.abs((feet @ rot_rpy(roll, pitch, 0.0))[:, axis] - feet[:, axis])
        assert np.all((moved > 0.0115) & (moved < 0.0165))
        np.testing.assert_array_equal(tilt_feet(feet, roll, pitch)[:, :2], feet[:, :2])
    middle = feet[[1, 4]]  # legs 2 and 5
    np.testing.assert_allclose(middle[:, 0], 0.0, atol=1e-12)
    moved = (middle @ rot_rpy(0.0, angle, 0.0))[:, 0]
    np.testing.assert_allclose(np.abs(moved), 0.0139, atol=5e-5)


def test_the_lps_filter_trails_a_robot_at_a_tenth_m_per_s_by_25_mm() -> None:
    """guidance README: (1 - alpha) v T / alpha at 10 Hz fixes, tau = 0.3 s, near v tau."""
    tau, period, v = CFG.guidance.lps_filter_tau_s, 1.0 / CFG.timing.lps_rate_hz, 0.1
    assert v == CFG.guidance.cruise_speed_mps
    filt = PositionFilter(tau, max_gap_s=1.0)
    for k in range(100):
        lag = v * k * period - filt.update(k * period, np.array([v * k * period, 0.0]))[0]
    alpha = 1.0 - math.exp(-period / tau)
    assert lag == pytest.approx((1.0 - alpha) * v * period / alpha, rel=1e-6)
    assert lag == pytest.approx(0.025, abs=0.0005)
    assert lag == pytest.approx(v * tau, abs=0.005)


def test_at_waypoint_is_half_a_step_and_ten_lps_noise_sigmas() -> None:
    assert pytest.approx(CFG.gait.step_size_m / 2) == AT_WAYPOINT_M
    assert 10 * CFG.sim.lps_noise_m <= AT_WAYPOINT_M
