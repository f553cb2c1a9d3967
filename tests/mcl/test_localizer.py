"""The streaming Localizer: frames in, poses with covariance out, the same answers as the batch run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rgbd_mcl import FilterConfig, Localizer
from rgbd_mcl.datasets.odometry import OdometryNoise, simulate_odometry
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.deadline import DeadlineController
from rgbd_mcl.mcl.motion import MotionNoise
from rgbd_mcl.pipeline.config import LocalizerConfig
from rgbd_mcl.pipeline.localize import localize
from rgbd_mcl.trajectory import Trajectory
from tests.builders import T_BC, FakeRoom, K, render, route

CONFIG = FilterConfig(particles=100, points=150, seed=3, motion=MotionNoise(trans_per_m=0.1, rot_per_m=0.1))


def drifting_odometry(poses: np.ndarray) -> np.ndarray:
    gt = Trajectory(0.1 * np.arange(len(poses)), poses)
    return simulate_odometry(gt, OdometryNoise(scale_translation=0.15, drift_rad_per_m=0.15), seed=1).poses


def test_streaming_updates_equal_the_batch_run(room_map: ColorPointMap) -> None:
    poses = route(25)
    odom = drifting_odometry(poses)
    batch = localize(FakeRoom(poses), room_map, config=LocalizerConfig(CONFIG),
                     odometry=Trajectory(0.1 * np.arange(len(poses)), odom), initial_pose=poses[0])
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(poses[0])
    streamed = []
    for i, T in enumerate(poses):
        depth, rgb = render(T @ T_BC)
        streamed.append(loc.update(0.1 * i, odom[i], depth, rgb))
    np.testing.assert_array_equal(np.stack([p.T_map_base for p in streamed]), batch.trajectory.poses)
    assert [p.iteration for p in streamed] == list(range(len(poses)))
    assert loc.frames == len(poses)
    errors = np.linalg.norm(np.stack([p.T_map_base[:2, 3] for p in streamed]) - poses[:, :2, 3], axis=1)
    dead_reckoning = np.linalg.norm(odom[:, :2, 3] - poses[:, :2, 3], axis=1)
    assert errors[-1] < 0.05 < dead_reckoning[-1]  # the map, not the odometry, holds the estimate
    assert errors[-5:].mean() < dead_reckoning[-5:].mean() / 3


def test_raw_depth_units_with_a_scale_equal_metres(room_map: ColorPointMap) -> None:
    T = route(1)[0]
    depth, rgb = render(T @ T_BC)
    raw = np.round(depth * 5000.0).astype(np.uint16)
    metres = raw.astype(np.float32) / np.float32(5000.0)
    a, b = Localizer(room_map, K, T_BC, CONFIG), Localizer(room_map, K, T_BC, CONFIG, depth_scale=5000.0)
    a.initialize(T)
    b.initialize(T)
    pa, pb = a.update(0.0, np.eye(4), metres, rgb), b.update(0.0, np.eye(4), raw, rgb)
    np.testing.assert_array_equal(pa.T_map_base, pb.T_map_base)
    assert pa.points == pb.points == CONFIG.points


def test_estimate_carries_a_6x6_covariance_and_the_particles(room_map: ColorPointMap) -> None:
    T = route(1)[0]
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(T)
    depth, rgb = render(T @ T_BC)
    pose = loc.update(1.5, np.eye(4), depth, rgb)
    assert pose.stamp == 1.5 and pose.particles == CONFIG.particles
    assert pose.covariance.shape == (6, 6)
    np.testing.assert_allclose(pose.covariance, pose.covariance.T)
    assert np.all(np.linalg.eigvalsh(pose.covariance) >= -1e-12)
    # a planar state holds z, roll and pitch fixed: their rows are zero, x, y and yaw are not
    diag = np.diag(pose.covariance)
    assert np.all(diag[[2, 3, 4]] == 0) and np.all(diag[[0, 1, 5]] > 0)
    poses, weights = loc.particles()
    assert poses.shape == (CONFIG.particles, 4, 4) and weights.shape == (CONFIG.particles,)
    assert weights.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(poses[:, 2, 3], 0.0)


def test_covariance_scale_scales_what_is_reported_and_nothing_the_filter_does(room_map: ColorPointMap) -> None:
    poses = route(6)
    odom = drifting_odometry(poses)
    runs = []
    for scale in (1.0, 0.25):
        loc = Localizer(room_map, K, T_BC, dataclasses.replace(CONFIG, covariance_scale=scale))
        loc.initialize(poses[0])
        runs.append([loc.update(0.1 * i, odom[i], *render(T @ T_BC)) for i, T in enumerate(poses)])
    for plain, scaled in zip(*runs, strict=True):
        np.testing.assert_array_equal(scaled.T_map_base, plain.T_map_base)  # the kernel keeps the set's spread
        np.testing.assert_allclose(scaled.covariance, 0.25 * plain.covariance, rtol=1e-12)


def test_initial_covariance_spreads_the_particles_as_asked(room_map: ColorPointMap) -> None:
    T = route(1)[0]
    sigma = np.array([0.2, 0.05, 0.1])
    cov = np.zeros((6, 6))
    cov[[0, 1, 5], [0, 1, 5]] = sigma**2
    loc = Localizer(room_map, K, T_BC, FilterConfig(particles=4000))
    loc.initialize(T, cov)
    spread = loc.filter.states.std(axis=1)
    np.testing.assert_allclose(spread, sigma, rtol=0.06)


def test_a_frame_without_enough_points_only_predicts(room_map: ColorPointMap) -> None:
    T = route(1)[0]
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(T)
    depth, rgb = render(T @ T_BC)
    before = loc.filter.states.copy()
    pose = loc.update(0.0, np.eye(4), np.zeros_like(depth), rgb)
    assert pose.points == 0
    assert loc.filter.states.shape == before.shape


def test_a_deadline_adapts_the_points_per_frame(room_map: ColorPointMap) -> None:
    poses = route(6)
    controller = DeadlineController(1000.0, min_points=20, max_points=400)  # a 1 ms deadline
    loc = Localizer(room_map, K, T_BC, FilterConfig(particles=100, points=400), deadline=controller)
    loc.initialize(poses[0])
    used = []
    for i, T in enumerate(poses):
        depth, rgb = render(T @ T_BC)
        used.append(loc.update(0.1 * i, T, depth, rgb).points)
    assert used[0] == 20  # the controller starts low and measures
    assert controller.iterations == len(poses)
    assert loc.base_config.points == 400  # what it was built with stays on record


def test_bad_inputs_are_refused(room_map: ColorPointMap) -> None:
    with pytest.raises(ConfigError, match="T_base_camera"):
        Localizer(room_map, K, np.eye(3))
    for scale in (0.0, 1e-300, 0.5, 1e7):  # 1e-300: every depth infinite
        with pytest.raises(ConfigError, match="depth_scale: expected depth units per metre, from 1 to 1e"):
            Localizer(room_map, K, T_BC, depth_scale=scale)
    loc = Localizer(room_map, None, T_BC, CONFIG)
    with pytest.raises(ConfigError, match="intrinsics"):
        loc.update(0.0, np.eye(4), np.zeros((48, 64), np.float32), np.zeros((48, 64, 3), np.uint8))
    with pytest.raises(ConfigError, match="initial pose"):
        loc.initialize(np.full((4, 4), np.nan))
    with pytest.raises(ConfigError, match="init_sigma"):
        loc.initialize(np.eye(4), sigma=np.array([0.1, 0.1]))
