"""Input checks: odometry no robot drives, a start pose off the map, the depth-scale hint."""

from __future__ import annotations

import numpy as np
import pytest

from rgbd_mcl.errors import DatasetError
from rgbd_mcl.geometry import matrix_from_planar, transform_points
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.pipeline.checks import (
    MAX_ODOMETRY_SPEED_M_S,
    check_odometry_steps,
    depth_scale_hint,
    overlap_fraction,
    pose_off_map,
)


def drive(x: np.ndarray) -> np.ndarray:
    return np.stack([matrix_from_planar(v, 0.0, 0.0) for v in x])


def test_odometry_that_jumps_between_two_frames_is_refused_with_its_times() -> None:
    t = 0.1 * np.arange(20)
    x = 0.05 * np.arange(20)  # 0.5 m/s
    check_odometry_steps(drive(x), t)
    check_odometry_steps(drive(x * 2 * MAX_ODOMETRY_SPEED_M_S * 0.9), t)  # fast, but a robot could
    x[12] = 1000.0  # one glitched pose: the particles followed it off the map and never came back
    with pytest.raises(DatasetError, match=r"odometry: moves 999\.5 m between the frames at t=1\.100000 and "
                                           r"t=1\.200000 s \(9\.99e\+03 m/s\)"):
        check_odometry_steps(drive(x), t)


def test_a_pose_more_than_the_margin_outside_the_map_is_named() -> None:
    xyz = np.array([[0, 0, 0], [10, 8, 2.5]], np.float32)
    point_map = ColorPointMap.from_rgb(xyz, np.full((2, 3), 128, np.uint8))
    assert pose_off_map(matrix_from_planar(5.0, 4.0, 0.0), point_map) is None
    assert pose_off_map(matrix_from_planar(11.5, -1.5, 0.0), point_map) is None  # just past the mapped edge
    said = pose_off_map(matrix_from_planar(1e6, 4.0, 0.0), point_map)
    assert said is not None and said.startswith("position (1e+06, 4, 0) lies 1e+06 m outside the map's bounds")


def test_the_depth_scale_hint_names_only_factors_that_give_a_camera_s_depths() -> None:
    """A start pose with its back to a wall, 2 m depths that miss the map: a thousandth shrinks the frame
    onto the camera, within 10 cm of the wall, and the hint blamed the depth scale ("times 0.001 it would
    overlap 100%") for what was a wrong --init."""
    rng = np.random.default_rng(0)
    wall = np.column_stack([rng.uniform(-1, 1, 2000), rng.uniform(-1, 1, 2000), np.full(2000, -0.05)])
    point_map = ColorPointMap.from_rgb(wall.astype(np.float32), rng.integers(0, 255, (2000, 3), np.uint8))
    points = np.column_stack([rng.uniform(-1, 1, 500), rng.uniform(-1, 1, 500), np.full(500, 2.0)])
    T = np.eye(4)  # the camera at the origin, looking along z: 2 m away is open space
    assert overlap_fraction(point_map, transform_points(T, points)) == 0.0
    assert overlap_fraction(point_map, transform_points(T, 0.001 * points)) == 1.0
    assert depth_scale_hint(point_map, T, points, 0.0) == ""
    # the same frame facing a wall 0.4 m off at 2 m: a TUM PNG read as millimetres (times 0.2) is named
    facing = np.column_stack([rng.uniform(-0.2, 0.2, 2000), rng.uniform(-0.2, 0.2, 2000), np.full(2000, 0.4)])
    point_map = ColorPointMap.from_rgb(facing.astype(np.float32), rng.integers(0, 255, (2000, 3), np.uint8))
    assert "with its depths times 0.2 it would overlap 100%" in depth_scale_hint(point_map, T, points, 0.0)
