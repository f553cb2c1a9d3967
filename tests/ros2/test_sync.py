"""The node's own arithmetic with known answers: odometry at an image stamp, image pairing, the update gate."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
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
