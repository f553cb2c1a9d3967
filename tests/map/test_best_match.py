"""``best_match``: the least match cost over the k nearest, which the grid finds without sorting.

The grid's pruned search must equal ``best_of(find_one(...))`` (the k nearest, sorted, then costed) bit
for bit, on every path: pruned cells, the rank check that sends a far best match back to the sorted
search, hash mode, cells too fine to prune, queries outside the grid, a smaller search radius.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rgbd_mcl.color import color_distance
from rgbd_mcl.map import ColorPointMap, build_index
from rgbd_mcl.map._find import best_match, find_one
from rgbd_mcl.map._search_kernels import best_of


@nb.njit
def _pruned(arrays, q, hsv, w, inv2c2, radius, k):  # type: ignore[no-untyped-def]
    out = np.empty(q.shape[0])
    idx, d2 = np.empty(k, np.int64), np.empty(k, np.float32)
    for j in range(q.shape[0]):
        out[j] = best_match(arrays, q[j, 0], q[j, 1], q[j, 2], radius, k, hsv[j, 0], hsv[j, 1], hsv[j, 2],
                            w[j], inv2c2, idx, d2)
    return out


@nb.njit
def _sorted(arrays, q, hsv, w, inv2c2, radius, k):  # type: ignore[no-untyped-def]
    out = np.empty(q.shape[0])
    idx, d2 = np.empty(k, np.int64), np.empty(k, np.float32)
    for j in range(q.shape[0]):
        n = find_one(arrays, q[j, 0], q[j, 1], q[j, 2], radius, k, idx, d2)
        out[j] = best_of(arrays.hsv, idx, d2, n, hsv[j, 0], hsv[j, 1], hsv[j, 2], w[j], inv2c2)
    return out


#: grid cells of R (3 x 3 x 3), R/2, R/3 (the finest pruned), R/4 (plain path), hash mode; the octree.
CONFIGS = [("grid", {}), ("grid", {"cell": 0.5}), ("grid", {"cell": 1 / 3}), ("grid", {"cell": 0.25}),
           ("grid", {"max_table_bytes": 0}), ("octree", {})]


@st.composite
def cloud(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(1, 1500))
    xyz = rng.normal(size=(n, 3)) * draw(st.floats(0.02, 0.3))
    if draw(st.booleans()):  # a lattice: exact ties and points on cell borders
        xyz = np.round(xyz * 32) / 32
    hsv = rng.uniform(0, 1, (n, 3))
    if draw(st.booleans()):
        hsv[:] = 0.5  # every colour equal: ties in cost as well as distance
    radius = draw(st.floats(0.03, 0.15))
    m = 800
    q = xyz[rng.integers(0, n, m)] + rng.normal(size=(m, 3)) * draw(st.floats(0.0, 0.2))
    q[: m // 20] += 3.0  # some queries outside the grid
    return (ColorPointMap(xyz.astype(np.float32), hsv.astype(np.float32)), radius, q.astype(np.float32),
            rng.uniform(0, 1, (m, 3)).astype(np.float32), rng.uniform(50, 5000, m).astype(np.float32))


@pytest.mark.parametrize(("name", "options"), CONFIGS)
@settings(max_examples=25, deadline=None)
@given(case=cloud(), k=st.sampled_from([1, 3, 20]), inv2c2=st.sampled_from([0.0, 8.0, 500.0]),
       shrink=st.sampled_from([1.0, 0.6]))
def test_pruned_search_equals_the_sorted_k_nearest(name, options, case, k, inv2c2, shrink):
    point_map, radius, q, hsv, w = case
    opts = {key: (v * radius if key == "cell" else v) for key, v in options.items()}
    arrays = build_index(name, point_map, radius, **opts).kernel_arrays()
    args = (arrays, q, hsv, w, inv2c2, radius * shrink, k)
    np.testing.assert_array_equal(_pruned(*args), _sorted(*args))


def test_a_better_coloured_point_beyond_the_k_nearest_does_not_count():
    """Three points along x; the farthest matches the observed colour. With k = 1 only the nearest may
    score, with k = 3 the colour match wins: the rank check has to send k = 1 to the sorted search."""
    # two far corners (beyond R) put the query inside the grid, where the pruned search runs
    xyz = np.array([[0.01, 0, 0], [0.02, 0, 0], [0.03, 0, 0], [-0.2, -0.2, -0.2], [0.2, 0.2, 0.2]], np.float32)
    hsv = np.array([[0.0, 1.0, 0.2], [0.0, 1.0, 0.2], [0.5, 1.0, 0.9], [0, 0, 0], [0, 0, 0]], np.float32)
    arrays = build_index("grid", ColorPointMap(xyz, hsv), 0.08).kernel_arrays()
    q = np.zeros((1, 3), np.float32)
    obs = np.array([[0.5, 1.0, 0.9]], np.float32)
    w, inv2c2 = np.array([100.0], np.float32), 8.0
    c_near = float(color_distance(hsv[0], obs[0])) ** 2 * inv2c2
    # k = 2: exactly k points lie nearer than the colour match, the edge of the rank check
    for k, expected in [(1, float(np.float32(1e-4) * w[0]) + c_near), (2, float(np.float32(1e-4) * w[0]) + c_near),
                        (3, float(np.float32(9e-4) * w[0]))]:
        got = _pruned(arrays, q, obs, w, inv2c2, 0.08, k)[0]
        assert got == pytest.approx(expected, rel=1e-6)
        assert got == _sorted(arrays, q, obs, w, inv2c2, 0.08, k)[0]


def test_rank_check_when_another_point_ties_the_match_distance():
    """As above with one more bad-coloured point as far as the colour match (after it in map order): the
    rank is counted a second time, ties by map index, and k = 2 must still exclude the colour match."""
    corners = [[-0.2, -0.2, -0.2], [0.2, 0.2, 0.2]]
    xyz = np.array([[0.01, 0, 0], [0.02, 0, 0], [0.03, 0, 0], [0, 0.03, 0], *corners], np.float32)
    bad, good = [0.0, 1.0, 0.2], [0.5, 1.0, 0.9]
    hsv = np.array([bad, bad, good, bad, bad, bad], np.float32)
    arrays = build_index("grid", ColorPointMap(xyz, hsv), 0.08).kernel_arrays()
    q, obs = np.zeros((1, 3), np.float32), np.array([good], np.float32)
    w, inv2c2 = np.array([100.0], np.float32), 8.0
    c_near = float(np.float32(1e-4) * w[0]) + float(color_distance(hsv[0], obs[0])) ** 2 * inv2c2
    for k, expected in [(1, c_near), (2, c_near), (3, float(np.float32(9e-4) * w[0]))]:
        got = _pruned(arrays, q, obs, w, inv2c2, 0.08, k)[0]
        assert got == pytest.approx(expected, rel=1e-6), k
        assert got == _sorted(arrays, q, obs, w, inv2c2, 0.08, k)[0]


def test_hue_wraps_around_in_the_match_cost():
    """Hues 0.98 and 0.02 are both red, 0.04 apart on the hue circle: cost d^2 w + (2 * 0.04 * s)^2 / (2 c^2),
    with s = min of the saturations = 0.5; a hue of 0.5 (cyan) costs (2 * 0.5 * 0.5)^2 / (2 c^2)."""
    xyz = np.array([[0.01, 0, 0], [-0.2, -0.2, -0.2], [0.2, 0.2, 0.2]], np.float32)
    hsv = np.array([[0.98, 0.5, 0.7], [0.5, 0.5, 0.7], [0.5, 0.5, 0.7]], np.float32)
    arrays = build_index("grid", ColorPointMap(xyz, hsv), 0.08).kernel_arrays()
    q, w, inv2c2 = np.zeros((1, 3), np.float32), np.array([100.0], np.float32), 8.0
    geometry = float(np.float32(1e-4) * w[0])
    red = _pruned(arrays, q, np.array([[0.02, 1.0, 0.7]], np.float32), w, inv2c2, 0.08, 1)[0]
    assert red == pytest.approx(geometry + (0.25 + (2 * 0.04 * 0.5) ** 2) * inv2c2, rel=1e-5)
    cyan = _pruned(arrays, q, np.array([[0.48, 0.5, 0.7]], np.float32), w, inv2c2, 0.08, 1)[0]
    assert cyan == pytest.approx(geometry + (2 * 0.5 * 0.5) ** 2 * inv2c2, rel=1e-5)


def test_no_neighbour_costs_infinity():
    arrays = build_index("grid", ColorPointMap(np.zeros((1, 3), np.float32), np.zeros((1, 3), np.float32)),
                         0.05).kernel_arrays()
    q = np.array([[0.2, 0, 0], [0, 0, 0.049], [np.nan, 0, 0]], np.float32)
    out = _pruned(arrays, q, np.zeros((3, 3), np.float32), np.ones(3, np.float32), 1.0, 0.05, 20)
    assert out[0] == np.inf and out[2] == np.inf
    assert out[1] == pytest.approx(0.049**2, rel=1e-6)


def test_flat_view_is_the_row_major_ravel():
    from rgbd_mcl.map._search_kernels import flat_view

    @nb.njit
    def flat(a):  # type: ignore[no-untyped-def]
        return flat_view(a)

    a = np.arange(15, dtype=np.float32).reshape(5, 3)
    np.testing.assert_array_equal(flat(a), a.ravel())
    with pytest.raises(nb.TypingError):
        flat(a[:, :2])  # not C-contiguous: no view without copying


def test_scalar_load_reads_the_item():
    """What the field's record loop reads with (that it stays a load, no gather: test_likelihood_field)."""
    from rgbd_mcl.map._search_kernels import scalar_load

    @nb.njit
    def loads(a, idx, out):  # type: ignore[no-untyped-def]
        for i in range(idx.shape[0]):
            out[i] = scalar_load(a, idx[i]) * np.float32(2.0)

    a = np.arange(1000, dtype=np.float32)
    idx = np.random.default_rng(0).integers(0, 1000, 256).astype(np.uint32)
    out = np.empty(256, np.float32)
    loads(a, idx, out)
    np.testing.assert_array_equal(out, 2 * a[idx])
    with pytest.raises(nb.TypingError):
        loads(a.reshape(10, 100), idx, out)  # one dimension only
