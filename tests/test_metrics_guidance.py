"""The guidance figures of the run summary (hexapod.metrics) on synthetic logs: the stop on a
stale LPS fix (standstill delay, drift while blind) and the truth cross-track."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexapod.metrics import STANDSTILL_MPS, _cross_track, _stale_stops
from hexapod.runlog import RunLog
from shared import messages as m
from shared.config import RobotConfig

CFG = RobotConfig()
DT = CFG.control_period_s
FIX_EVERY = round(CFG.timing.control_rate_hz / CFG.timing.lps_rate_hz)


def log_of(speed: list[float], lost: tuple[float, float] | None = None) -> RunLog:
    """A body moving along +x at `speed[k]` (m/s) over tick k; LPS at its rate, none in the
    `lost` interval [t0, t1) of bus time."""
    log, x = RunLog(), 0.0
    for k, v in enumerate(speed):
        t = k * DT
        log.by_key["truth/state"].append(
            m.TruthState(
                stamp=t,
                tick=k,
                position=np.array([x, 0.0, 0.1]),
                rpy=np.zeros(3),
                feet=np.zeros((6, 3)),
                contact=np.ones(6, bool),
                force=np.zeros(6),
                body_ground_contact=False,
            )
        )
        x += v * DT
        if k % FIX_EVERY == 0 and not (lost and lost[0] <= t < lost[1]):
            log.by_key["sensors/lps"].append(
                m.LpsFix(stamp=t, position=np.array([x, 0.0, 0.1]), valid=True)
            )
    return log


def profile(*pieces: tuple[float, float]) -> list[float]:
    """(seconds, speed) pieces -> speed per tick."""
    return [v for seconds, v in pieces for _ in range(round(seconds / DT))]


def test_stop_delay_is_from_the_last_fix_to_the_start_of_the_standstill() -> None:
    # last fix at 2.0 s (none in [2.05, 5)), walks on for 0.4 s, then stands still
    log = log_of(profile((2.4, 0.1), (4.0, 0.0)), lost=(2.05, 5.0))
    out = _stale_stops(log, CFG)
    assert out["lps_dropouts"] == 1
    assert out["stopped_on_stale_s"] == pytest.approx(0.4)
    assert out["drift_while_stale_m"] == pytest.approx(0.0)


def test_a_pause_too_short_for_a_standstill_is_not_one() -> None:
    # 0.1 s still at 2.2 s (under STANDSTILL_S), then on until 3.0 s
    speeds = profile((2.2, 0.1), (0.1, 0.0), (0.7, 0.1), (3.0, 0.0))
    out = _stale_stops(log_of(speeds, lost=(2.05, 5.0)), CFG)
    assert out["stopped_on_stale_s"] == pytest.approx(1.0)


def test_slow_creep_counts_as_standstill_and_shows_as_drift() -> None:
    creep = 0.5 * STANDSTILL_MPS
    out = _stale_stops(log_of(profile((2.2, 0.1), (3.0, creep)), lost=(2.05, 4.5)), CFG)
    assert out["stopped_on_stale_s"] == pytest.approx(0.2)
    # from 2.2 s until the fix returns at 4.5 s
    assert out["drift_while_stale_m"] == pytest.approx(creep * 2.3, rel=0.02)


def test_a_robot_that_stops_only_after_the_fix_returns_did_not_stop() -> None:
    out = _stale_stops(log_of(profile((5.0, 0.1), (2.0, 0.0)), lost=(2.05, 4.0)), CFG)
    assert out["lps_dropouts"] == 1
    assert out["stopped_on_stale_s"] is None and out["drift_while_stale_m"] is None


def test_the_worst_of_several_dropouts_counts() -> None:
    speeds = profile((2.3, 0.1), (1.7, 0.0), (1.5, 0.1), (2.5, 0.0))
    log = log_of(speeds, lost=(2.05, 3.0))
    log.by_key["sensors/lps"] = [f for f in log.get("sensors/lps") if not 5.05 <= f.stamp < 6.5]
    out = _stale_stops(log, CFG)
    assert out["lps_dropouts"] == 2
    assert out["stopped_on_stale_s"] == pytest.approx(0.5)  # 0.3 s in the first, 0.5 s here


def test_fix_gaps_within_the_max_age_are_no_dropout() -> None:
    # one lost fix at 10 Hz: a 0.2 s gap, within timing.max_age_lps_s
    assert CFG.timing.max_age_lps_s >= 2 / CFG.timing.lps_rate_hz
    out = _stale_stops(log_of(profile((4.0, 0.1)), lost=(2.05, 2.15)), CFG)
    assert out == {"lps_dropouts": 0, "stopped_on_stale_s": None, "drift_while_stale_m": None}


def test_invalid_fixes_are_no_fixes() -> None:
    log = log_of(profile((2.4, 0.1), (3.0, 0.0)))
    log.by_key["sensors/lps"] = [
        dataclasses.replace(f, valid=not 2.05 <= f.stamp < 4.0) for f in log.get("sensors/lps")
    ]
    assert _stale_stops(log, CFG)["stopped_on_stale_s"] == pytest.approx(0.4)


def test_cross_track_is_the_distance_to_the_nearest_segment() -> None:
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    points = np.array([[1.0, 0.03], [1.0, -0.05], [2.04, 1.0], [2.1, -0.1], [1.9, 0.05]])
    np.testing.assert_allclose(
        _cross_track(points, square), [0.03, 0.05, 0.04, np.hypot(0.1, 0.1), 0.05]
    )
