"""localize(), its input checks, map building from a dataset, and simulated odometry, on a ray-cast room."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from rgbd_mcl.datasets.base import Dataset, RGBDFrame
from rgbd_mcl.datasets.odometry import OdometryNoise, simulate_odometry
from rgbd_mcl.errors import ConfigError, DatasetError, MapFormatError
from rgbd_mcl.evaluation import ate
from rgbd_mcl.geometry import matrix_from_planar, matrix_from_xyz_rpy
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.filter import FilterConfig, filter_config_from_dict
from rgbd_mcl.mcl.likelihood import SensorModel
from rgbd_mcl.mcl.motion import MotionNoise
from rgbd_mcl.mcl.observation import sample_observation
from rgbd_mcl.pipeline.checks import LocalizationWarning, check_map, odometry_at_frames, overlap_fraction
from rgbd_mcl.pipeline.config import LocalizerConfig, localizer_config_from_document
from rgbd_mcl.pipeline.localize import build_map_from_dataset, localize
from rgbd_mcl.trajectory import Trajectory
from tests.builders import ROOM, T_BC, FakeRoom, K, render, route


def test_fake_room_is_a_dataset() -> None:
    assert isinstance(FakeRoom(route(3)), Dataset)


def test_map_from_dataset_lies_on_the_walls(room_map: ColorPointMap) -> None:
    xyz = room_map.xyz.astype(np.float64)
    wall = np.minimum(np.abs(xyz), np.abs(xyz - ROOM)).min(axis=1)
    assert len(room_map) > 5000
    assert np.percentile(wall, 99) < 0.02


def test_map_building_needs_ground_truth_and_skips_frames_without() -> None:
    ds = FakeRoom(route(4))
    ds.groundtruth = lambda: None  # type: ignore[method-assign]
    with pytest.raises(DatasetError, match="needs ground-truth poses"):
        build_map_from_dataset(ds)
    poses = route(4)
    gt = poses.copy()
    gt[1:] = np.nan
    ds = FakeRoom(poses)
    ds.groundtruth = lambda: gt  # type: ignore[method-assign]
    only_first = build_map_from_dataset(ds, voxel=0.05)
    ds1 = FakeRoom(poses[:1])
    assert len(only_first) == len(build_map_from_dataset(ds1, voxel=0.05))


def test_observation_samples_valid_pixels_only() -> None:
    depth, rgb = render(route(1)[0] @ T_BC)
    depth[:, :20] = 0.0
    frame = RGBDFrame(0.0, depth, rgb)
    obs = sample_observation(frame.depth, frame.rgb, K, 200, np.random.default_rng(0))
    assert len(obs) == 200
    assert (obs.points[:, 2] > 0).all()
    u = obs.points[:, 0] * K.fx / obs.points[:, 2] + K.cx
    assert (u > 19.5).all()
    sparse = np.zeros_like(depth)
    sparse[5, 5:15] = 2.0
    few = sample_observation(sparse, rgb, K, 200, np.random.default_rng(0))
    assert len(few) == 10  # the few valid pixels are found even though a random sample misses them
    near = sample_observation(frame.depth, frame.rgb, K, 200, np.random.default_rng(0), max_depth=1.5)
    assert (near.points[:, 2] <= 1.5).all()


def test_map_checks_units_colour_and_overlap(room_map: ColorPointMap) -> None:
    check_map(room_map)
    with pytest.raises(MapFormatError, match=r"millimetres; scale its coordinates by 0\.001"):
        check_map(ColorPointMap(room_map.xyz * 1000.0, room_map.hsv))
    grey = ColorPointMap(room_map.xyz, np.full_like(room_map.hsv, 0.5))
    with pytest.raises(MapFormatError, match="no colour.*--no-color"):
        check_map(grey)
    check_map(grey, use_color=False)
    pts = room_map.xyz[:500].astype(np.float64)
    assert overlap_fraction(room_map, pts) == 1.0
    assert overlap_fraction(room_map, pts + 10.0) == 0.0


def config(index: str = "grid", **kw: object) -> LocalizerConfig:
    base = {"particles": 100, "points": 150, "seed": 3, "motion": MotionNoise(trans_per_m=0.1, rot_per_m=0.1)}
    return LocalizerConfig(filter=FilterConfig(**{**base, **kw}), index=index)  # type: ignore[arg-type]


def test_localize_tracks_through_odometry_drift(room_map: ColorPointMap) -> None:
    poses = route()
    gt = Trajectory(0.1 * np.arange(len(poses)), poses)
    noise = OdometryNoise(scale_translation=0.15, drift_rad_per_m=0.15)
    odom = simulate_odometry(gt, noise, seed=1)
    ds = FakeRoom(poses)
    seen: list[tuple[int, float]] = []
    result = localize(
        ds,
        room_map,
        config=config(),
        odometry=odom,
        initial_pose=poses[0],
        on_record=lambda r, s: seen.append((r.iteration, s.timestamp)),
    )
    # each frame read once, and the first once more by the checks before the run (prepare)
    assert ds.rendered == len(poses) + 1
    assert seen == [(i, 0.1 * i) for i in range(len(poses))]
    s = result.summary
    assert s["odometry_ate_rmse_m"] > 0.04
    assert s["ate_rmse_m"] < 0.03 and s["ate_rmse_m"] < s["odometry_ate_rmse_m"] / 3
    assert s["predict_only_frames"] == 0 and s["first_frame_overlap"] > 0.9
    assert s["frames"] == len(poses) and s["mode"] == "tracking"
    for key in ("ate_max_m", "yaw_rmse_deg", "iteration_ms_median", "phase_ms_median", "hz", "config"):
        assert key in s
    assert localizer_config_from_document(s["config"]) == config()  # the summary replays the run's config
    np.testing.assert_allclose(ate(result.trajectory, gt).rmse, s["ate_rmse_m"], rtol=1e-9)


def test_localize_6dof_state(room_map: ColorPointMap) -> None:
    poses = route(20)
    gt = Trajectory(0.1 * np.arange(20), poses)
    odom = simulate_odometry(gt, OdometryNoise(scale_translation=0.15, drift_rad_per_m=0.15), seed=2)
    result = localize(
        FakeRoom(poses),
        room_map,
        odometry=odom,
        initial_pose=poses[0],
        config=config("octree", state="6dof", particles=400),
    )
    s = result.summary
    # the default 6-DOF start spread is 5 cm and 2 deg; the walls pull every axis in. 400 particles: over
    # filter seeds 0..5 ATE is 2.9-4.2 cm (200 particles: 3.5-5.6 cm) against 14.8 cm for odometry
    assert s["ate_rmse_m"] < 0.045 and s["ate_rmse_m"] < s["odometry_ate_rmse_m"] / 3
    assert s["rot_rmse_deg"] < 2.0


def test_frames_without_points_only_predict(room_map: ColorPointMap) -> None:
    poses = route(8)
    ds = FakeRoom(poses, odometry=poses, blank=(3, 4))
    with pytest.warns(LocalizationWarning, match="2 of 8 frames had fewer than"):
        result = localize(ds, room_map, config=config(), initial_pose=poses[0])
    assert result.summary["predict_only_frames"] == 2
    assert [r.points for r in result.records][2:6] == [150, 0, 0, 150]
    # blind, the estimate follows the odometry and its position covariance grows; the next view shrinks it
    area = [np.linalg.det(r.estimate.covariance[:2, :2]) for r in result.records]
    assert area[2] < area[3] < area[4] and area[5] < area[4]


def test_initial_pose_off_the_map_is_refused(room_map: ColorPointMap) -> None:
    poses = route(3)
    far = matrix_from_planar(30.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match="map does not overlap the first frame"):
        localize(FakeRoom(poses, odometry=poses), room_map, config=config(), initial_pose=far)
    mm = ColorPointMap(room_map.xyz * 1000.0, room_map.hsv)
    with pytest.raises(MapFormatError, match="millimetres"):
        localize(FakeRoom(poses, odometry=poses), mm, config=config(), initial_pose=poses[0])


def test_low_overlap_warns(room_map: ColorPointMap) -> None:
    poses = route(3)
    keep = room_map.xyz[:, 2] > 1.5  # the top of the walls only: about a sixth of what the camera sees
    with pytest.warns(LocalizationWarning, match="overlaps the map little"):
        localize(
            FakeRoom(poses, odometry=poses), room_map.subset(keep), config=config(), initial_pose=poses[0]
        )


def test_odometry_is_required_and_must_cover_every_frame(room_map: ColorPointMap) -> None:
    poses = route(4)
    with pytest.raises(DatasetError, match="no odometry; pass one"):
        localize(FakeRoom(poses), room_map, config=config(), initial_pose=poses[0])
    short = Trajectory(0.1 * np.arange(3), poses[:3])
    with pytest.raises(DatasetError, match="odometry covers 3 of 4 frames; frame 3"):
        odometry_at_frames(short, 0.1 * np.arange(4))


def test_global_localization_uses_the_free_floor(room_map: ColorPointMap) -> None:
    poses = route(3)
    result = localize(
        FakeRoom(poses, odometry=poses), room_map, config=config(particles=64), initial_pose=None
    )
    assert result.summary["mode"] == "global" and result.summary["first_frame_overlap"] is None
    assert len(result.records) == 3


def test_global_localization_converges_below_20_cm(room_map: ColorPointMap) -> None:
    poses = route(20)
    gt = Trajectory(0.1 * np.arange(20), poses)
    odom = simulate_odometry(gt, OdometryNoise(scale_translation=0.15, drift_rad_per_m=0.15), seed=3)
    result = localize(FakeRoom(poses), room_map, odometry=odom, config=config(particles=3000), initial_pose=None)
    errors = [r.position_error_m for r in result.records]
    assert max(errors[-5:]) < 0.2, errors  # found within 15 frames, and it stays found
    assert errors[0] > 0.2  # it did not start there


def test_filter_config_from_dict_roundtrip_and_errors() -> None:
    cfg = FilterConfig(
        particles=50,
        state="6dof",
        motion=MotionNoise(),
        sensor=SensorModel(map_sigma=0.01),
        regeneration_sigma=(0.01,) * 6,
    )
    assert filter_config_from_dict(dataclasses.asdict(cfg)) == cfg
    assert filter_config_from_dict({}) == FilterConfig()
    with pytest.raises(ConfigError, match="unknown field"):
        filter_config_from_dict({"particle": 3})
    with pytest.raises(ConfigError, match="motion: unknown field"):
        filter_config_from_dict({"motion": {"bogus": 1}})
    with pytest.raises(ConfigError, match="particles"):
        filter_config_from_dict({"particles": 1})


# ----------------------------------------------------------------------------------------- odometry_sim


def groundtruth_6dof(n: int = 40) -> Trajectory:
    s = np.linspace(0.0, 1.0, n)
    xyz = np.stack([2.0 * s, 0.5 * np.sin(3 * s), 0.1 * s], axis=1)
    rpy = np.stack([0.05 * np.sin(5 * s), 0.1 * s, 1.2 * s], axis=1)
    return Trajectory(0.1 * np.arange(n), matrix_from_xyz_rpy(xyz, rpy))


def test_zero_noise_odometry_equals_ground_truth() -> None:
    gt = groundtruth_6dof()
    odom = simulate_odometry(gt, OdometryNoise().scaled(0.0), seed=5)
    np.testing.assert_allclose(odom.poses, gt.poses, atol=1e-9)
    np.testing.assert_array_equal(odom.timestamps, gt.timestamps)


def test_odometry_noise_is_seeded_and_starts_at_the_true_pose() -> None:
    gt = groundtruth_6dof()
    a = simulate_odometry(gt, seed=1)
    b = simulate_odometry(gt, seed=1)
    c = simulate_odometry(gt, seed=2)
    np.testing.assert_array_equal(a.poses, b.poses)
    assert not np.allclose(a.poses, c.poses)
    np.testing.assert_array_equal(a.poses[0], gt.poses[0])
    assert np.linalg.norm(a.positions[-1] - gt.positions[-1]) > 0.01


def test_scale_drift_scales_the_path_length() -> None:
    gt = groundtruth_6dof()
    odom = simulate_odometry(gt, OdometryNoise().scaled(0.0)._replace(scale_translation=0.1))
    length = lambda t: np.linalg.norm(np.diff(t.positions, axis=0), axis=1).sum()
    assert length(odom) == pytest.approx(1.1 * length(gt), rel=1e-9)


def test_rotation_drift_turns_about_the_given_axis() -> None:
    n = 11
    gt = Trajectory(np.arange(n, dtype=float), matrix_from_planar(np.linspace(0, 1, n), 0.0, 0.0))
    noise = OdometryNoise().scaled(0.0)._replace(drift_rad_per_m=0.2, drift_axis=(0.0, 0.0, 1.0))
    odom = simulate_odometry(gt, noise)
    yaw = np.arctan2(odom.poses[-1, 1, 0], odom.poses[-1, 0, 0])
    assert yaw == pytest.approx(0.2, abs=1e-9)
    assert np.allclose(odom.poses[:, 2, 3], 0.0)  # a turn about z keeps the path in the plane
    with pytest.raises(ConfigError, match="drift_axis"):
        simulate_odometry(gt, noise._replace(drift_axis=(0.0, 0.0, 0.0)))
    for axis in ((0.0, 1e300, 1e300), (0.0, 1e-320, 1e-320)):  # its norm overflowed, or underflowed to 0
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            tilted = simulate_odometry(gt, noise._replace(drift_axis=axis))
        np.testing.assert_allclose(tilted.poses, simulate_odometry(gt, noise._replace(drift_axis=(0, 1, 1))).poses)
    with pytest.raises(ConfigError, match=">= 0"):
        simulate_odometry(gt, noise._replace(trans_m_per_m=-1.0))


def test_no_warning_on_a_clean_run(room_map: ColorPointMap) -> None:
    poses = route(4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        localize(FakeRoom(poses, odometry=poses), room_map, config=config(), initial_pose=poses[0])


@pytest.mark.parametrize("up", ["y", "-z"])
def test_a_rotated_map_gives_the_same_trajectory_and_covariance_rotated(room_map: ColorPointMap, up: str) -> None:
    """The recording and its map in a y-up (or upside-down) world: every pose is the z-up run's turned
    into that world, and so is the covariance: its position block turns with the world, its rotation
    block (in the estimate's own frame) does not."""
    from rgbd_mcl.frames import rotation_to_z_up

    R = rotation_to_z_up(up).T  # R_map_work, a signed permutation: the rotated map is exact in float32
    poses = route(10)
    odom = simulate_odometry(Trajectory(0.1 * np.arange(10), poses), OdometryNoise(scale_translation=0.1), seed=1)
    cfg = config(state="6dof", particles=100)
    z_up = localize(FakeRoom(poses), room_map, odometry=odom, initial_pose=poses[0], config=cfg)

    class Turned(FakeRoom):
        def groundtruth(self) -> np.ndarray:
            return R @ super().groundtruth()

    turned_map = ColorPointMap(room_map.xyz @ R[:3, :3].T.astype(np.float32), room_map.hsv)
    turned = localize(Turned(poses), turned_map, odometry=odom, initial_pose=R @ poses[0], config=cfg, up=up)

    J = np.eye(6)
    J[:3, :3] = R[:3, :3]
    for a, b in zip(z_up.records, turned.records, strict=True):
        np.testing.assert_allclose(b.T_map_base, R @ a.T_map_base, atol=1e-9)
        np.testing.assert_allclose(b.estimate.covariance, J @ a.estimate.covariance @ J.T, atol=1e-12)
    assert np.abs(z_up.records[-1].estimate.covariance[3:, 3:]).max() > 0  # a rotation block to compare
    for key in ("ate_rmse_m", "nees_mean", "covariance_2sigma_fraction"):
        assert turned.summary[key] == pytest.approx(z_up.summary[key], rel=1e-6)
