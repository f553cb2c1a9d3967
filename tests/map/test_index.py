"""The exact indexes (grid, octree) against a float32 brute force and scipy's cKDTree.

How ties are compared: results are sorted by (distance, original map index). cKDTree orders equal
distances, and cuts a tie group at k, as its tree happens to, so

* on clouds on a dyadic lattice (coordinates multiples of 1/16 m, radii 1/8-1/2 m, hence points exactly
  on cell borders) float32 and float64 distances are both exact: the reference is every point cKDTree
  finds within R (k = n), sorted by (distance, index) and cut at k, and ours must equal it exactly;
* on random float clouds the reference is a float32 brute force doing the kernels' arithmetic, which
  must match bit for bit; cKDTree must agree up to distances within 1e-6 of each other or of R.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map import ColorPointMap, build_index
from rgbd_mcl.map._find import find_one as find_one_any
from rgbd_mcl.map.grid import GridIndex
from rgbd_mcl.map.grid import find_one as grid_find_one
from rgbd_mcl.map.octree import OctreeIndex
from rgbd_mcl.map.octree import find_one as octree_find_one

#: (name, options): grid dense, grid with cells of R/2, grid in hash mode, octree, one-point leaves.
CONFIGS = [("grid", {}), ("grid", {"cell_fraction": 0.5}), ("grid", {"max_table_bytes": 0}),
           ("octree", {}), ("octree", {"bucket": 1})]
#: k values across the selection paths: streaming (<= 4), scratch + buckets, streaming again (> 128).
KS = [1, 2, 4, 5, 7, 20, 130]
FAST = settings(max_examples=40, deadline=None)


def make_index(name: str, xyz: np.ndarray, radius: float, options: dict[str, float]):
    opts = dict(options)
    if "cell_fraction" in opts:
        opts["cell"] = radius * opts.pop("cell_fraction")
    pm = ColorPointMap(np.asarray(xyz, np.float32), np.zeros((len(xyz), 3), np.float32))
    return build_index(name, pm, radius, **opts)


def brute_force(xyz: np.ndarray, q: np.ndarray, radius: float, k: int):
    """Reference with the kernels' float32 arithmetic: d^2 = (dx dx + dy dy) + dz dz < R^2."""
    xyz, q = np.asarray(xyz, np.float32), np.asarray(q, np.float32)
    d = xyz[None, :, :] - q[:, None, :]
    d2 = (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2]
    r2 = np.float32(radius) * np.float32(radius)
    idx = np.full((len(q), k), -1, np.int64)
    dist = np.full((len(q), k), np.inf, np.float32)
    counts = np.zeros(len(q), np.int64)
    for j in range(len(q)):
        sel = np.flatnonzero(d2[j] < r2)
        sel = sel[np.lexsort((sel, d2[j, sel]))][:k]
        counts[j] = len(sel)
        idx[j, : len(sel)] = sel
        dist[j, : len(sel)] = np.sqrt(d2[j, sel])
    return idx, dist, counts


def kdtree_all_sorted(xyz: np.ndarray, q: np.ndarray, radius: float, k: int):
    """cKDTree's neighbours within R (all of them), sorted by (distance, index), cut at k."""
    tree = cKDTree(np.asarray(xyz, np.float64))
    d, i = tree.query(np.asarray(q, np.float64), k=len(xyz), distance_upper_bound=radius)
    d, i = d.reshape(len(q), -1), i.reshape(len(q), -1)
    idx = np.full((len(q), k), -1, np.int64)
    dist = np.full((len(q), k), np.inf)
    for j in range(len(q)):
        ok = np.isfinite(d[j])
        order = np.lexsort((i[j, ok], d[j, ok]))[:k]
        idx[j, : len(order)] = i[j, ok][order]
        dist[j, : len(order)] = d[j, ok][order]
    return idx, dist


lattice = st.integers(-16, 16).map(lambda v: v / 16.0)


@st.composite
def lattice_case(draw):
    n = draw(st.integers(1, 60))
    xyz = np.array(draw(st.lists(st.tuples(lattice, lattice, lattice), min_size=n, max_size=n)))
    if draw(st.booleans()):  # duplicates: repeat some points exactly
        xyz = np.concatenate([xyz, xyz[: draw(st.integers(1, n))]])
    half = st.integers(-40, 40).map(lambda v: v / 32.0)  # lattice and half-lattice queries
    q = np.array(draw(st.lists(st.tuples(half, half, half), min_size=1, max_size=12)))
    radius = draw(st.sampled_from([0.125, 0.25, 0.5]))
    return xyz, q, radius, draw(st.sampled_from(KS))


coord = st.floats(-1.0, 1.0, allow_nan=False, width=32)


@st.composite
def float_case(draw):
    n = draw(st.integers(1, 80))
    xyz = np.array(draw(st.lists(st.tuples(coord, coord, coord), min_size=n, max_size=n)), np.float32)
    if draw(st.booleans()):
        xyz = np.concatenate([xyz, xyz[: draw(st.integers(1, n))]])
    near = xyz[draw(st.lists(st.integers(0, len(xyz) - 1), min_size=1, max_size=8))]
    noise = np.array(draw(st.lists(st.tuples(coord, coord, coord), min_size=len(near), max_size=len(near))))
    q = np.concatenate([near + 0.2 * noise, noise]).astype(np.float32)
    radius = draw(st.floats(0.02, 0.8))
    return xyz, q, radius, draw(st.sampled_from(KS))


@pytest.mark.parametrize(("name", "options"), CONFIGS)
@FAST
@given(case=lattice_case())
def test_lattice_clouds_equal_kdtree_exactly(name, options, case):
    xyz, q, radius, k = case
    res = make_index(name, xyz, radius, options).find(q, k)
    ref_idx, ref_dist = kdtree_all_sorted(xyz, q, radius, k)
    np.testing.assert_array_equal(res.indices, ref_idx)
    np.testing.assert_array_equal(res.distances, ref_dist.astype(np.float32))
    np.testing.assert_array_equal(res.counts, (ref_idx >= 0).sum(axis=1))


@pytest.mark.parametrize(("name", "options"), CONFIGS)
@FAST
@given(case=float_case())
def test_float_clouds_equal_float32_brute_force(name, options, case):
    xyz, q, radius, k = case
    res = make_index(name, xyz, radius, options).find(q, k)
    idx, dist, counts = brute_force(xyz, q, radius, k)
    np.testing.assert_array_equal(res.indices, idx)
    np.testing.assert_array_equal(res.distances, dist)
    np.testing.assert_array_equal(res.counts, counts)


@pytest.mark.parametrize("name", ["grid", "octree"])
@FAST
@given(case=float_case())
def test_float_clouds_agree_with_kdtree_up_to_near_ties(name, case):
    xyz, q, radius, k = case
    res = make_index(name, xyz, radius, {}).find(q, k)
    tree = cKDTree(xyz.astype(np.float64))
    d, i = tree.query(q.astype(np.float64), k=len(xyz), distance_upper_bound=radius)
    d, i = d.reshape(len(q), -1), i.reshape(len(q), -1)
    for j in range(len(q)):
        ok = np.isfinite(d[j]) & (d[j] < radius * (1 - 1e-6))  # clearly inside R
        ours = res.indices[j, : res.counts[j]]
        ours_d = res.distances[j, : res.counts[j]].astype(np.float64)
        sure = i[j, ok][d[j, ok] < (ours_d[-1] - 1e-6 if res.counts[j] == k else np.inf)]
        assert set(sure) <= set(ours)  # every reference point clearly before our k-th is ours too
        np.testing.assert_allclose(ours_d, np.linalg.norm(xyz[ours] - q[j], axis=1), rtol=1e-5, atol=1e-6)
        assert np.all(ours_d < radius * (1 + 1e-6))
        if res.counts[j] < k:
            assert res.counts[j] >= ok.sum()  # nothing clearly inside R was dropped


@pytest.mark.parametrize(("name", "options"), CONFIGS)
def test_empty_results_far_queries_and_padding(name, options):
    xyz = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], np.float32)
    index = make_index(name, xyz, 0.15, options)
    q = np.array([[5, 5, 5], [-1e6, 0, 0], [1e30, -1e30, 3e38], [np.nan, 0, 0], [0, 0, 0]], np.float32)
    res = index.find(q, k=5)
    np.testing.assert_array_equal(res.counts, [0, 0, 0, 0, 3])
    np.testing.assert_array_equal(res.indices[:4], -1)
    assert np.all(np.isinf(res.distances[:4]))
    np.testing.assert_array_equal(res.indices[4], [0, 1, 2, -1, -1])  # 0.1 = 0.1: the lower index first
    assert res.indices.dtype == np.int64 and res.distances.dtype == np.float32
    assert res.indices.shape == res.distances.shape == (5, 5)


@pytest.mark.parametrize(("name", "options"), CONFIGS)
@pytest.mark.parametrize("k", [1, 20, 150])
def test_duplicates_beyond_the_scratch_come_back_by_index(name, options, k):
    # 600 copies of one point and a far one: more candidates than the 256-entry scratch holds
    xyz = np.concatenate([np.tile([[0.5, 0.5, 0.5]], (600, 1)), [[3.0, 3.0, 3.0]]]).astype(np.float32)
    rng = np.random.default_rng(0)
    xyz[:600] += rng.integers(-2, 3, (600, 3)) / 1024.0  # few distinct distances, many exact ties
    q = np.array([[0.5, 0.5, 0.5], [0.501, 0.499, 0.5]], np.float32)
    res = make_index(name, xyz, 0.1, options).find(q, k)
    idx, dist, counts = brute_force(xyz, q, 0.1, k)
    np.testing.assert_array_equal(res.indices, idx)
    np.testing.assert_array_equal(res.distances, dist)
    np.testing.assert_array_equal(res.counts, counts)


@pytest.mark.parametrize(("name", "options"), CONFIGS)
def test_find_one_on_kernel_arrays_agrees_with_find(name, options):
    rng = np.random.default_rng(1)
    xyz = rng.uniform(0, 1, (500, 3)).astype(np.float32)
    index = make_index(name, xyz, 0.2, options)
    arrays = index.kernel_arrays()
    order = arrays[2]
    np.testing.assert_array_equal(arrays[0], xyz[order])  # xyz and hsv first, in internal order
    assert arrays[0].dtype == arrays[1].dtype == np.float32 and arrays[1].shape == (500, 3)
    own = grid_find_one if name == "grid" else octree_find_one
    q = rng.uniform(-0.1, 1.1, (30, 3)).astype(np.float32)
    res = index.find(q, 7)
    for kernel in (own, find_one_any):
        for dtype in (np.int64, np.int32):
            out_idx, out_d2 = np.empty(7, dtype), np.empty(7, np.float32)
            for j, (x, y, z) in enumerate(q):
                n = kernel(arrays, float(x), float(y), float(z), 0.2, 7, out_idx, out_d2)
                assert n == res.counts[j]
                np.testing.assert_array_equal(order[out_idx[:n]], res.indices[j, :n])
                np.testing.assert_array_equal(np.sqrt(out_d2[:n]), res.distances[j, :n])


@pytest.mark.parametrize(("name", "options"), CONFIGS)
def test_smaller_search_radius_through_find_one(name, options):
    rng = np.random.default_rng(2)
    xyz = rng.uniform(0, 1, (400, 3)).astype(np.float32)
    arrays = make_index(name, xyz, 0.2, options).kernel_arrays()
    out_idx, out_d2 = np.empty(20, np.int64), np.empty(20, np.float32)
    for x, y, z in rng.uniform(0, 1, (20, 3)).astype(np.float32):
        n = find_one_any(arrays, x, y, z, 0.07, 20, out_idx, out_d2)
        idx, _, counts = brute_force(xyz, np.array([[x, y, z]]), 0.07, 20)
        assert n == counts[0]
        np.testing.assert_array_equal(arrays.order[out_idx[:n]], idx[0, :n])


def test_grid_modes_and_memory():
    rng = np.random.default_rng(3)
    pm = ColorPointMap(rng.uniform(0, 2, (2000, 3)).astype(np.float32), np.zeros((2000, 3), np.float32))
    dense = GridIndex(pm, 0.1)
    hashed = GridIndex(pm, 0.1, max_table_bytes=0)
    assert (dense.mode, hashed.mode) == ("dense", "hash")
    copies = pm.xyz.nbytes + pm.hsv.nbytes
    assert copies < hashed.nbytes < copies + 2000 * (8 + 64)  # O(n): permutation + occupied-cell table
    assert dense.nbytes > copies
    q = rng.uniform(0, 2, (200, 3)).astype(np.float32)
    a, b = dense.find(q), hashed.find(q)
    np.testing.assert_array_equal(a.indices, b.indices)
    # a huge box with a tiny cell must not try to allocate a dense table
    far = ColorPointMap(np.array([[0, 0, 0], [1e3, 1e3, 1e3]], np.float32), np.zeros((2, 3), np.float32))
    assert GridIndex(far, 0.01).mode == "hash"


def test_octree_structure():
    rng = np.random.default_rng(4)
    pm = ColorPointMap(rng.uniform(0, 1, (3000, 3)).astype(np.float32), np.zeros((3000, 3), np.float32))
    tree = OctreeIndex(pm, 0.1, bucket=8)
    a = tree.kernel_arrays()
    first, count, skip = a.nodes[:, 0], a.nodes[:, 1], a.nodes[:, 2]
    leaves = skip == np.arange(len(skip)) + 1
    assert count[0] == 3000 and skip[0] == len(skip)
    assert np.all(count[leaves] <= 8)
    np.testing.assert_array_equal(np.sort(np.concatenate([np.arange(f, f + c) for f, c in
                                                          zip(first[leaves], count[leaves])])),
                                  np.arange(3000))  # leaves partition the points
    xyz = a.xyz
    for i in np.flatnonzero(leaves)[:50]:
        pts = xyz[first[i]: first[i] + count[i]]
        assert np.all(pts >= a.boxes[i, :3]) and np.all(pts <= a.boxes[i, 3:])


@pytest.mark.parametrize("name", ["grid", "octree"])
def test_bad_input_raises_clear_errors(name):
    pm = ColorPointMap(np.zeros((3, 3), np.float32), np.zeros((3, 3), np.float32))
    index = build_index(name, pm, 0.1)
    with pytest.raises(ValueError, match="shape"):
        index.find(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="shape"):
        index.find(np.zeros(3))
    with pytest.raises(ValueError, match="k"):
        index.find(np.zeros((1, 3)), k=0)
    for radius in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match="radius"):
            build_index(name, pm, radius)
        with pytest.raises(ConfigError, match="radius"):
            (GridIndex if name == "grid" else OctreeIndex)(pm, radius)
    empty = ColorPointMap(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32))
    with pytest.raises(ConfigError, match="empty"):
        (GridIndex if name == "grid" else OctreeIndex)(empty, 0.1)
    with pytest.raises(ConfigError):
        GridIndex(pm, 0.1, cell=0.0) if name == "grid" else OctreeIndex(pm, 0.1, bucket=0)


def test_protocol_attributes():
    from rgbd_mcl.map.index import NeighbourIndex

    pm = ColorPointMap(np.zeros((3, 3), np.float32), np.zeros((3, 3), np.float32))
    for name in ("grid", "octree", "lookup", "field"):
        index = build_index(name, pm, 0.1)
        assert isinstance(index, NeighbourIndex)
        assert index.name == name and index.radius == 0.1 and index.point_map is pm
        assert index.nbytes > 0


def test_kernel_arrays_carry_a_stamp_of_the_kernel_sources(tmp_path):
    from rgbd_mcl.map._search_kernels import source_stamp

    pm = ColorPointMap(np.zeros((3, 3), np.float32), np.zeros((3, 3), np.float32))
    names = ("grid", "octree", "lookup", "field")
    stamps = {build_index(name, pm, 0.1).kernel_arrays().stamp.dtype for name in names}
    assert len(stamps) == 4  # one per kernel module
    f = tmp_path / "kernel.py"
    f.write_text("x = 1\n")
    before = source_stamp(str(f)).dtype
    f.write_text("x = 2\n")
    assert source_stamp(str(f)).dtype != before  # a changed kernel changes the arrays' numba type


def test_an_index_beyond_the_memory_budget_is_refused_before_building() -> None:
    from rgbd_mcl._limits import set_memory_budget
    from rgbd_mcl.map.index import BUILD_BYTES_PER_POINT

    rng = np.random.default_rng(0)
    m = ColorPointMap.from_rgb(rng.uniform(0, 1, (10_000, 3)), rng.random((10_000, 3)))
    set_memory_budget(10_000 * BUILD_BYTES_PER_POINT - 1)
    try:
        with pytest.raises(ConfigError, match=r"map of 10,000 points: its grid index takes about 1,600,000 bytes"):
            build_index("grid", m, 0.08)
        set_memory_budget(10_000 * BUILD_BYTES_PER_POINT)
        assert build_index("grid", m, 0.08).find(m.xyz[:1]).counts[0] >= 1
    finally:
        set_memory_budget(None)
