"""The snapshot ring (six, newest last, shift left, oldest dropped) and the pose history that
tags each snapshot with the body pose (and the attitude) at its depth image's stamp."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from services.height.ring import RING_SIZE, PoseHistory, SnapshotRing, same_view


def push(ring: SnapshotRing, i: int, shape: tuple[int, int] = (4, 5)) -> int:
    depth = np.full(shape, 100 + i, np.uint16)
    pose, attitude = np.array([i, 0, 0.1, 0]), (0.01 * i, -0.02 * i)
    return ring.push(depth, 0.001 * (i + 1), np.full(4, i), pose, 10.0 + i, attitude)


def test_ring_keeps_the_last_six_newest_last() -> None:
    ring = SnapshotRing()
    assert RING_SIZE == 6 and len(ring.view()) == 0
    assert [push(ring, i) for i in range(3)] == [0, 1, 2]
    view = ring.view()
    np.testing.assert_array_equal(view.seq, [0, 1, 2])
    for i in range(3, 8):
        push(ring, i)
    view = ring.view()
    assert len(ring) == len(view) == 6
    np.testing.assert_array_equal(view.seq, [2, 3, 4, 5, 6, 7])  # 0 and 1 dropped out
    np.testing.assert_array_equal(view.stamp, 10.0 + np.arange(2, 8))
    np.testing.assert_array_equal(view.depth[:, 0, 0], 100 + np.arange(2, 8))
    np.testing.assert_array_equal(view.pose[:, 0], np.arange(2, 8))
    np.testing.assert_allclose(view.attitude, np.array([0.01, -0.02]) * np.arange(2, 8)[:, None])
    np.testing.assert_array_equal(view.intrinsics[:, 0], np.arange(2, 8))
    np.testing.assert_allclose(view.scale_m, 0.001 * np.arange(3, 9))


def test_a_new_image_size_clears_the_ring() -> None:
    ring = SnapshotRing()
    for i in range(4):
        push(ring, i)
    assert push(ring, 4, shape=(6, 7)) == 4  # sequence numbers keep counting
    view = ring.view()
    assert len(view) == 1 and view.depth.shape == (1, 6, 7) and view.seq[0] == 4
    ring.clear()
    assert len(ring.view()) == 0


def test_pose_history_interpolates_at_the_image_stamp() -> None:
    h = PoseHistory()
    h.add(1.0, np.array([0.0, 0.0, 0.10, math.pi - 0.1]))
    h.add(1.1, np.array([0.01, 0.02, 0.12, -math.pi + 0.1]))  # yaw crosses +-pi
    got = h.at(1.025, tolerance_s=0.1)
    np.testing.assert_allclose(got[:3], [0.0025, 0.005, 0.105])
    assert math.isclose(got[3], math.pi - 0.05)  # the short way round, not through 0
    np.testing.assert_allclose(h.at(1.1, 0.0), [0.01, 0.02, 0.12, -math.pi + 0.1])


def test_an_attitude_history_interpolates_roll_and_pitch_as_angles() -> None:
    h = PoseHistory(angles=(0, 1))
    h.add(2.0, np.array([0.02, -0.04]))
    h.add(2.02, np.array([0.04, -0.02]))
    np.testing.assert_allclose(h.at(2.005, tolerance_s=0.1), [0.025, -0.035])
    h.add(2.04, np.array([math.pi - 0.01, 0.0]))  # nonsense for a body, but an angle
    h.add(2.06, np.array([-math.pi + 0.01, 0.0]))
    assert math.isclose(h.at(2.05, 0.1)[0], math.pi)


def test_pose_history_holds_the_end_within_tolerance_only() -> None:
    h = PoseHistory()
    assert h.at(1.0, 1.0) is None
    h.add(1.0, np.array([1.0, 2.0, 0.1, 0.0]))
    h.add(1.02, np.array([1.1, 2.0, 0.1, 0.0]))
    np.testing.assert_allclose(h.at(1.07, 0.1), [1.1, 2.0, 0.1, 0.0])
    np.testing.assert_allclose(h.at(0.95, 0.1), [1.0, 2.0, 0.1, 0.0])
    assert h.at(1.2, 0.1) is None and h.at(0.8, 0.1) is None


def test_pose_history_order_repeats_and_reset() -> None:
    h = PoseHistory(maxlen=3, reset_s=1.0)
    h.add(2.0, np.array([2.0, 0, 0, 0]))
    h.add(1.9, np.array([1.9, 0, 0, 0]))  # a little late: sorted in
    h.add(2.0, np.array([2.5, 0, 0, 0]))  # the same stamp again: replaced
    assert len(h) == 2
    np.testing.assert_allclose(h.at(1.95, 0.0)[0], (1.9 + 2.5) / 2)
    h.add(2.1, np.zeros(4))
    h.add(2.2, np.zeros(4))
    assert len(h) == 3 and h.at(1.9, 0.05) is None  # the oldest fell out
    h.add(0.5, np.array([0.5, 0, 0, 0]))  # time went back: a new run
    assert len(h) == 1 and h.at(0.5, 0.0)[0] == 0.5


@given(
    st.floats(0.0, 100.0),
    st.lists(st.floats(0.001, 0.1), min_size=2, max_size=20),
    st.floats(0.0, 1.0),
    st.floats(-3.0, 3.0),
)
def test_pose_history_is_exact_on_linear_motion(
    t0: float, gaps: list[float], where: float, yaw_rate: float
) -> None:
    """Sampled uniform motion is recovered at any time in between (yaw unwrapped)."""
    stamps = t0 + np.concatenate([[0.0], np.cumsum(gaps)])
    velocity = np.array([0.1, -0.05, 0.01, yaw_rate])
    h = PoseHistory()
    for t in stamps:
        pose = velocity * (t - t0)
        pose[3] = math.remainder(pose[3], 2 * math.pi)
        h.add(float(t), pose)
    t = t0 + where * (stamps[-1] - t0)
    got = h.at(float(t), 0.0)
    want = velocity * (t - t0)
    np.testing.assert_allclose(got[:3], want[:3], atol=1e-9)
    assert abs(math.remainder(got[3] - want[3], 2 * math.pi)) < 1e-7


def test_a_snapshot_from_where_the_newest_was_taken_is_the_same_view() -> None:
    pose = np.array([1.0, 2.0, 0.1, 3.1])
    assert same_view(pose, pose + np.array([0.005, -0.005, 0.002, 0.0]))
    assert same_view(pose, pose + np.array([0.0, 0.0, 0.0, 0.017 - 2 * np.pi]))  # wrapped, < 1 deg
    assert not same_view(pose, pose + np.array([0.011, 0.0, 0.0, 0.0]))
    assert not same_view(pose, pose + np.array([0.0, 0.0, 0.0, 0.018]))  # > 1 deg
    assert not same_view(pose, pose + np.array([0.05, 0.0, 0.0, 0.0]))  # half a step
