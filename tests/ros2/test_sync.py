"""The node's own arithmetic with known answers: odometry at an image stamp, image pairing, the update gate."""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rgbd_mcl.ros2.sync import FramePairs, PoseTrack, moved_enough


def planar(x: float, y: float, yaw_deg: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    T[:2, 3] = x, y
    return T


def test_odometry_between_two_samples_is_interpolated_not_the_nearer_one_nor_reversed() -> None:
    track = PoseTrack()
    track.add(1.2, planar(1.0, 2.0, 40.0))  # out of order: sorted by stamp
    track.add(1.0, planar(0.0, 0.0, 0.0))
    T = track.at(1.05)
    np.testing.assert_allclose(T[:2, 3], [0.25, 0.5], atol=1e-12)
    assert np.isclose(Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)[2], 10.0)  # slerp, 1/4 of the way
    np.testing.assert_array_equal(track.at(1.2), planar(1.0, 2.0, 40.0))  # a sample's own stamp: the sample
    assert track.at(0.5) is None and track.at(1.25) is None  # not covered (yet): no guess
    track.add(2.0, planar(2.0, 2.0, 40.0))
    assert track.at(1.6) is None  # 0.8 s between two samples: a gap, not interpolated


def test_a_repeated_stamp_replaces_its_sample() -> None:
    track = PoseTrack()
    track.add(1.0, planar(0.0, 0.0, 0.0))
    track.add(1.0, planar(5.0, 0.0, 0.0))
    track.add(1.1, planar(6.0, 0.0, 0.0))
    np.testing.assert_allclose(track.at(1.05)[:2, 3], [5.5, 0.0])


def test_time_that_jumps_back_clears_the_history_as_tf2_does() -> None:
    """A restarted replay, or one sample stamped in the future: the newer samples held the track's 2000
    places, and every sample after the jump was dropped as the oldest, so no frame found odometry again."""
    track = PoseTrack(keep=10)
    for k in range(10):
        assert track.add(100.0 + 0.1 * k, planar(5.0, 0.0, 0.0)) is None
    assert track.add(100.5, planar(5.0, 0.0, 0.0)) is None  # out of order by less than a second: kept
    assert track.add(0.0, planar(0.0, 0.0, 0.0)) == pytest.approx(100.9)
    track.add(0.1, planar(1.0, 0.0, 0.0))
    np.testing.assert_allclose(track.at(0.05)[:2, 3], [0.5, 0.0])
    assert track.at(100.4) is None  # the history before the jump is gone


def test_a_frame_waits_for_odometry_only_while_it_keeps_coming() -> None:
    """Counted from the newest sample's arrival: a queue of frames after the stream stopped is dropped at
    once, where each frame waited odom_wait in turn (a queue of n frames: n x odom_wait)."""
    track, stop = PoseTrack(), threading.Event()
    track.add(1.0, planar(0.0, 0.0, 0.0))
    track.arrived = time.perf_counter() - 10.0  # the stream stopped 10 s ago
    started = time.perf_counter()
    assert track.wait_at(2.0, 1.0, 0.0, stop) is None
    assert time.perf_counter() - started < 0.5
    track.add(1.9, planar(1.9, 0.0, 0.0))  # it comes again: a frame just ahead of it waits for the next sample
    threading.Timer(0.2, lambda: track.add(2.1, planar(2.1, 0.0, 0.0))).start()
    np.testing.assert_allclose(track.wait_at(2.0, 1.0, 0.0, stop)[:2, 3], [2.0, 0.0], atol=1e-9)


def image(t: float) -> SimpleNamespace:
    return SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=int(t), nanosec=round((t % 1) * 1e9))))


def test_images_pair_by_stamp_and_only_the_newest_pair_waits() -> None:
    pairs = FramePairs(tolerance=0.01)
    pairs.add("depth", image(1.0))
    pairs.add("rgb", image(1.5))  # no depth near it: waits
    pairs.add("rgb", image(1.005))  # pairs with the depth at 1.0
    pairs.add("depth", image(1.5))
    assert pairs.made == 2 and pairs.superseded == 1  # the worker took neither: the older pair is dropped
    stamp, _, _, _ = pairs.take(timeout=0.0)
    assert stamp == 1.5 and pairs.take(timeout=0.0) is None


def test_the_update_gate_opens_on_distance_or_on_turning() -> None:
    start = planar(1.0, 1.0, 90.0)
    assert not moved_enough(start, planar(1.0, 1.005, 90.0), 0.01, 0.01)
    assert moved_enough(start, planar(1.0, 1.02, 90.0), 0.01, 0.01)
    assert moved_enough(start, planar(1.0, 1.0, 91.0), 0.01, 0.01)
