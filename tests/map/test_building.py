import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rgbd_mcl.camera import XTION
from rgbd_mcl.errors import ConfigError, DatasetError
from rgbd_mcl.map.building import VoxelAccumulator, build_map, frame_points
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.sim import CameraNoise, RGBDCamera, build_apartment

POSES = [
    np.array([1.5, 3.05, 0.0]),
    np.array([5.0, 3.55, 2.8]),
    np.array([2.6, 6.9, -0.4]),
    np.array([8.0, 1.3, 1.0]),
]


def hue_close(a, b, atol):
    d = np.abs(a - b) % 1.0
    return np.minimum(d, 1.0 - d) <= atol


def assert_maps_equal(a: ColorPointMap, b: ColorPointMap, atol=1e-5):
    assert len(a) == len(b)
    np.testing.assert_allclose(a.xyz, b.xyz, atol=atol)
    # hue is circular and meaningless where saturation vanishes
    ok = hue_close(a.hsv[:, 0], b.hsv[:, 0], 1e-4) | (a.hsv[:, 1] < 1e-4)
    assert ok.all()
    np.testing.assert_allclose(a.hsv[:, 1:], b.hsv[:, 1:], atol=atol)


def random_batches(rng, n_batches, n, spread):
    return [
        (rng.uniform(-spread, spread, (n, 3)).astype(np.float32), rng.random((n, 3)).astype(np.float32))
        for _ in range(n_batches)
    ]


@pytest.mark.parametrize("max_pending", [10, 1000, 10**9])
def test_incremental_downsampling_equals_downsampling_the_union(max_pending):
    batches = random_batches(np.random.default_rng(0), 12, 3000, 0.5)
    acc = VoxelAccumulator(0.05, max_pending=max_pending)
    for xyz, hsv in batches:
        acc.add(xyz, hsv)
    union = ColorPointMap(np.concatenate([b[0] for b in batches]), np.concatenate([b[1] for b in batches]))
    assert acc.n_points == len(union)
    assert_maps_equal(acc.result(), union.voxel_downsample(0.05))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 6), st.floats(0.01, 0.3))
def test_incremental_downsampling_property(seed, n_batches, voxel):
    batches = random_batches(np.random.default_rng(seed), n_batches, 200, 1.0)
    acc = VoxelAccumulator(voxel, max_pending=300)
    for xyz, hsv in batches:
        acc.add(xyz, hsv)
    union = ColorPointMap(np.concatenate([b[0] for b in batches]), np.concatenate([b[1] for b in batches]))
    assert_maps_equal(acc.result(), union.voxel_downsample(voxel))


def test_min_count_drops_voxels_seen_once():
    acc = VoxelAccumulator(1.0)
    acc.add(np.array([[0.5, 0.5, 0.5], [0.6, 0.5, 0.5], [3.5, 0.5, 0.5]]), np.full((3, 3), 0.5, np.float32))
    assert len(acc.result()) == 2
    np.testing.assert_allclose(acc.result(min_count=2).xyz, [[0.55, 0.5, 0.5]], atol=1e-6)


@pytest.fixture(scope="module")
def rendered():
    scene = build_apartment(0)
    cam = RGBDCamera(scene, noise=CameraNoise(disparity_step=0.0).noiseless())
    rng = np.random.default_rng(0)
    frames = [cam.render(p, rng, stride=2) for p in POSES]
    return scene, cam, frames, [cam.T_world_camera(p) for p in POSES]


def test_back_projected_points_land_on_the_scene_surfaces(rendered):
    scene, cam, frames, T = rendered
    K = cam.frame_intrinsics(2)
    for frame, T_wc in zip(frames, T):
        xyz, hsv = frame_points(frame, T_wc, K)
        assert len(xyz) == (frame.depth > 0).sum() and hsv.shape == xyz.shape
        sample = np.random.default_rng(1).choice(len(xyz), 4000, replace=False)
        assert scene.distance_to_surface(xyz[sample]).max() < 1e-4
        near, _ = frame_points(frame, T_wc, K, stride=2, max_depth=2.0)
        assert 0 < len(near) < len(xyz) / 4


def test_build_map_equals_voxel_downsample_of_all_frames(rendered):
    scene, cam, frames, T = rendered
    K = cam.frame_intrinsics(2)
    built = build_map(iter(frames), iter(T), K, voxel=0.03)
    pts = [frame_points(f, t, K) for f, t in zip(frames, T)]
    union = ColorPointMap(np.concatenate([p[0] for p in pts]), np.concatenate([p[1] for p in pts]))
    assert_maps_equal(built, union.voxel_downsample(0.03))
    # voxel means stay near the surfaces (only edges and corners average two faces)
    sample = np.random.default_rng(1).choice(len(built), 8000, replace=False)
    assert np.percentile(scene.distance_to_surface(built.xyz[sample]), 95) < 0.01


def test_build_map_needs_one_pose_per_frame(rendered):
    _, cam, frames, T = rendered
    with pytest.raises(DatasetError):
        build_map(frames, T[:-1], cam.frame_intrinsics(2))
    with pytest.raises(DatasetError):
        build_map(frames, T, XTION)  # frames are 320x240
    with pytest.raises(ConfigError):
        VoxelAccumulator(0.0)
