"""LookupIndex: its documented approximation, memory bound and kernel contract."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map import ColorPointMap
from rgbd_mcl.map._find import find_one as find_one_any
from rgbd_mcl.map.lookup import MIN_NEAREST_FRACTION, LookupIndex, find_one

coord = st.floats(-1.0, 1.0, allow_nan=False, width=32)


def cloud(xyz: np.ndarray) -> ColorPointMap:
    xyz = np.asarray(xyz, np.float32)
    return ColorPointMap(xyz, np.zeros_like(xyz))


def surface_cloud(step: float = 0.02) -> np.ndarray:
    """A 1 m x 1 m floor and a 1 m x 0.6 m wall sampled every 2 cm, with 2 mm noise (a tiny room)."""
    rng = np.random.default_rng(0)
    s = (np.arange(int(1 / step)) + 0.5) * step
    u, v = np.meshgrid(s, s[: int(0.6 / step)], indexing="ij")
    floor = np.stack(np.meshgrid(s, s, [0.0], indexing="ij"), -1).reshape(-1, 3)
    wall = np.stack([u.ravel(), np.zeros(u.size), v.ravel()], -1)
    return (np.concatenate([floor, wall]) + rng.normal(0, 0.002, (len(floor) + len(wall), 3))).astype(np.float32)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 60), data=st.data(), radius=st.floats(0.05, 0.5))
def test_returned_point_is_within_radius_and_its_true_distance(n, data, radius):
    xyz = np.array(data.draw(st.lists(st.tuples(coord, coord, coord), min_size=n, max_size=n)), np.float32)
    q = np.array(data.draw(st.lists(st.tuples(coord, coord, coord), min_size=1, max_size=20)), np.float32)
    q = np.concatenate([q, xyz[: 5] + 0.05 * q[: min(5, len(q))].mean(0)]).astype(np.float32)
    index = LookupIndex(cloud(xyz), radius)
    res = index.find(q, k=3)
    assert set(np.unique(res.counts)) <= {0, 1}
    assert np.all(res.indices[:, 1:] == -1) and np.all(np.isinf(res.distances[:, 1:]))
    hit = res.counts == 1
    true = np.linalg.norm(xyz[res.indices[hit, 0]] - q[hit], axis=1)
    np.testing.assert_allclose(res.distances[hit, 0], true, rtol=1e-5, atol=1e-7)
    assert np.all(res.distances[hit, 0] < np.float32(radius))
    # a query whose own voxel centre sits on a map point always gets a neighbour
    exact = index.find(xyz, k=1)
    assert np.all(exact.counts == 1)
    assert np.all(exact.distances[:, 0] <= index.voxel * np.sqrt(3) + 1e-6)


def test_nearest_fraction_on_a_surface_cloud():
    xyz = surface_cloud()
    rng = np.random.default_rng(1)
    q = (xyz[rng.integers(0, len(xyz), 3000)] + rng.normal(0, 0.03, (3000, 3))).astype(np.float32)
    index = LookupIndex(cloud(xyz), 0.08)
    res = index.find(q, k=1)
    d, _ = cKDTree(xyz.astype(np.float64)).query(q.astype(np.float64), distance_upper_bound=0.08)
    has = np.isfinite(d)
    nearest = np.mean((res.counts[has] == 1) & (res.distances[has, 0] <= d[has] * (1 + 1e-6) + 1e-7))
    assert nearest >= MIN_NEAREST_FRACTION
    assert np.mean(res.counts[has]) >= 0.95  # nearly every query with a neighbour gets one
    assert not np.any(res.counts[~has])  # never one beyond R


def test_memory_bound_grows_the_voxel():
    xyz = surface_cloud()
    default = LookupIndex(cloud(xyz), 0.08)
    bound = default.nbytes // 2
    small = LookupIndex(cloud(xyz), 0.08, max_bytes=bound)
    assert small.nbytes <= bound < default.nbytes
    assert small.voxel > default.voxel == pytest.approx(0.08 / 5)
    given_voxel = LookupIndex(cloud(xyz), 0.08, voxel=0.01)
    assert given_voxel.voxel == 0.01
    with pytest.raises(ConfigError, match="max_bytes"):
        LookupIndex(cloud(xyz), 0.08, max_bytes=1000)


def test_find_one_on_kernel_arrays_agrees_with_find():
    xyz = surface_cloud()
    index = LookupIndex(cloud(xyz), 0.08)
    arrays = index.kernel_arrays()
    np.testing.assert_array_equal(arrays[0], xyz[arrays[2]])
    assert arrays[1].shape == arrays[0].shape and arrays[1].dtype == np.float32
    rng = np.random.default_rng(2)
    q = (xyz[rng.integers(0, len(xyz), 50)] + rng.normal(0, 0.05, (50, 3))).astype(np.float32)
    res = index.find(q, k=4)
    out_idx, out_d2 = np.empty(4, np.int64), np.empty(4, np.float32)
    for kernel in (find_one, find_one_any):
        for j, (x, y, z) in enumerate(q):
            n = kernel(arrays, x, y, z, 0.08, 4, out_idx, out_d2)
            assert n == res.counts[j]
            if n:
                assert arrays.order[out_idx[0]] == res.indices[j, 0]
                assert np.sqrt(out_d2[0]) == res.distances[j, 0]


def test_far_and_invalid_queries():
    index = LookupIndex(cloud(surface_cloud()), 0.08)
    q = np.array([[50, 50, 50], [-1e30, 0, 0], [np.nan, 0.5, 0.0], [0.5, 0.5, 0.0]], np.float32)
    np.testing.assert_array_equal(index.find(q, k=1).counts, [0, 0, 0, 1])


def test_bad_input_raises_clear_errors():
    pm = cloud(np.zeros((3, 3)))
    index = LookupIndex(pm, 0.1)
    with pytest.raises(ValueError, match="shape"):
        index.find(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="k"):
        index.find(np.zeros((1, 3)), k=0)
    for radius in (0.0, -0.5):
        with pytest.raises(ConfigError, match="radius"):
            LookupIndex(pm, radius)
    with pytest.raises(ConfigError, match="voxel"):
        LookupIndex(pm, 0.1, voxel=0.0)
    with pytest.raises(ConfigError, match="empty"):
        LookupIndex(cloud(np.zeros((0, 3))), 0.1)
