"""FieldIndex: the lookup's answers from its own layout, its records, memory bound and kernel contract."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map import ColorPointMap, build_index
from rgbd_mcl.map._find import find_one
from rgbd_mcl.map.field import FieldIndex
from rgbd_mcl.map.lookup import LookupIndex
from tests.map.test_index_lookup import surface_cloud

coord = st.floats(-1.0, 1.0, allow_nan=False, width=32)


def coloured(xyz: np.ndarray, seed: int = 0) -> ColorPointMap:
    xyz = np.asarray(xyz, np.float32)
    return ColorPointMap(xyz, np.random.default_rng(seed).random(xyz.shape).astype(np.float32))


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 60), data=st.data(), radius=st.floats(0.05, 0.5))
def test_find_is_the_lookups_answer_within_the_radius(n, data, radius):
    xyz = np.array(data.draw(st.lists(st.tuples(coord, coord, coord), min_size=n, max_size=n)), np.float32)
    q = np.array(data.draw(st.lists(st.tuples(coord, coord, coord), min_size=1, max_size=20)), np.float32)
    q = np.concatenate([q, xyz[:5] + 0.05 * q[: min(5, len(q))].mean(0)]).astype(np.float32)
    pm = coloured(xyz)
    field, lookup = FieldIndex(pm, radius), LookupIndex(pm, radius)
    got, want = field.find(q, k=3), lookup.find(q, k=3)
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)
    hit = got.counts == 1
    assert set(np.unique(got.counts)) <= {0, 1}
    true = np.linalg.norm(xyz[got.indices[hit, 0]] - q[hit], axis=1)
    np.testing.assert_allclose(got.distances[hit, 0], true, rtol=1e-5, atol=1e-7)
    assert np.all(got.distances[hit, 0] < np.float32(radius))


def test_each_record_holds_its_voxels_point_in_voxel_units():
    pm = coloured(surface_cloud())
    index = FieldIndex(pm, 0.08)
    a = index.kernel_arrays()
    assert a.cells.dtype == np.float32 and a.cells.shape == (a.fine.shape[0] * 6,)
    cells = a.cells.reshape(-1, 6)
    hit = a.fine >= 0
    assert 0 < hit.sum() < hit.size
    np.testing.assert_allclose(cells[hit, :3] * a.voxel + a.origin, a.xyz[a.fine[hit]], atol=1e-5)
    np.testing.assert_array_equal(cells[hit, 3:], a.hsv[a.fine[hit]])
    assert np.isnan(cells[~hit]).all()
    np.testing.assert_array_equal(a.limits, 4 * a.cdims)
    np.testing.assert_array_equal(a.xyz, pm.xyz[a.order])


def test_the_scoring_reads_the_record_find_answers_from_and_nothing_outside_the_field():
    """voxel_of and record_of, the scoring loop's reads: where find (the lookup's answer) has a point,
    the record holds it and its colour; where the query lies outside the field, at NaN or infinity, no
    point (x NaN) and no read past the tables (an unchecked one could fault)."""
    import numba as nb

    from rgbd_mcl.map.kernels import U32, record_of, voxel_of

    @nb.njit
    def records(a, q):  # type: ignore[no-untyped-def]
        out = np.empty((q.shape[0], 6), np.float32)
        lim = a.limits
        for j in range(q.shape[0]):
            slot, voxel, inside = voxel_of(U32(a.cdims[1]), U32(a.cdims[2]), lim[0], lim[1], lim[2], q[j, 0], q[j, 1],
                                           q[j, 2])
            out[j] = record_of(a.coarse, a.cells, slot, voxel, inside)
        return out

    index = FieldIndex(coloured(surface_cloud()), 0.08)
    a = index.kernel_arrays()
    metres = (np.random.default_rng(1).random((400, 3)) * (a.limits * a.voxel) + a.origin).astype(np.float32)
    got = records(a, ((metres - a.origin) / a.voxel).astype(np.float32))
    found = index.find(metres, k=1)
    hit = found.counts == 1
    assert 0 < hit.sum() < hit.size
    point = index.point_map.xyz[found.indices[hit, 0]]
    np.testing.assert_allclose(got[hit, :3] * a.voxel + a.origin, point, atol=1e-5)
    np.testing.assert_array_equal(got[hit, 3:], index.point_map.hsv[found.indices[hit, 0]])
    edge = a.limits
    far = np.array([edge, edge - 0.5 + [1, 0, 0], -edge, [-0.5, 0, 0], [1e30, 0, 0], [np.nan, 1, 1], [np.inf, 0, 0],
                    [-np.inf, 0, 0], [0, 0, 2**33]], np.float32)
    assert np.isnan(records(a, far)[:, 0]).all()

    @nb.njit
    def record(a, slot, voxel, inside):  # type: ignore[no-untyped-def]
        return record_of(a.coarse, a.cells, U32(slot), U32(voxel), inside)

    # a query outside the field lands on a slot that exists (voxel_of): ``inside`` alone must mask the
    # record there, even a slot and voxel that hold one (block 0's, which a masked read falls back to)
    slot = int(np.flatnonzero(a.coarse == 0)[0])
    block = a.cells.reshape(-1, 64, 6)[0]
    voxel = int(np.flatnonzero(~np.isnan(block[:, 0]))[0])
    np.testing.assert_array_equal(record(a, slot, voxel, True), block[voxel])
    assert np.isnan(record(a, slot, voxel, False)[0])


def test_memory_bound_counts_the_records_and_grows_the_voxel():
    pm = coloured(surface_cloud())
    default = FieldIndex(pm, 0.08)
    lookup = LookupIndex(pm, 0.08)
    assert default.voxel == lookup.voxel == pytest.approx(0.08 / 5)
    assert default.nbytes > lookup.nbytes + default.kernel_arrays().cells.nbytes - 1
    bound = default.nbytes // 2
    small = FieldIndex(pm, 0.08, max_bytes=bound)
    assert small.nbytes <= bound < default.nbytes and small.voxel > default.voxel
    with pytest.raises(ConfigError, match="max_bytes"):
        FieldIndex(pm, 0.08, max_bytes=1000)


def test_a_field_past_its_32_bit_offsets_is_refused(monkeypatch):
    pm = coloured(surface_cloud())
    fits = FieldIndex(pm, 0.08).kernel_arrays().cells.size
    monkeypatch.setattr("rgbd_mcl.map.field.MAX_TABLE_ENTRIES", fits - 1)  # 2^32 floats would be 16 GiB
    with pytest.raises(ConfigError, match="max_bytes: .* 2\\^32 entries"):
        FieldIndex(pm, 0.08)


def test_find_one_on_kernel_arrays_agrees_with_find():
    xyz = surface_cloud()
    index = build_index("field", coloured(xyz), 0.08)
    assert isinstance(index, FieldIndex) and index.name == "field"
    arrays = index.kernel_arrays()
    rng = np.random.default_rng(2)
    q = (xyz[rng.integers(0, len(xyz), 50)] + rng.normal(0, 0.05, (50, 3))).astype(np.float32)
    res = index.find(q, k=4)
    out_idx, out_d2 = np.empty(4, np.int64), np.empty(4, np.float32)
    for j, (x, y, z) in enumerate(q):
        n = find_one(arrays, x, y, z, 0.08, 4, out_idx, out_d2)
        assert n == res.counts[j]
        if n:
            assert arrays.order[out_idx[0]] == res.indices[j, 0]
            assert np.sqrt(out_d2[0]) == res.distances[j, 0]


def test_far_and_invalid_queries_and_bad_input():
    index = FieldIndex(coloured(surface_cloud()), 0.08)
    q = np.array([[50, 50, 50], [-1e30, 0, 0], [np.nan, 0.5, 0.0], [0.5, 0.5, 0.0]], np.float32)
    np.testing.assert_array_equal(index.find(q, k=1).counts, [0, 0, 0, 1])
    pm = coloured(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="shape"):
        FieldIndex(pm, 0.1).find(np.zeros((4, 2)))
    for radius in (0.0, -0.5):
        with pytest.raises(ConfigError, match="radius"):
            FieldIndex(pm, radius)
    with pytest.raises(ConfigError, match="voxel"):
        FieldIndex(pm, 0.1, voxel=0.0)
    with pytest.raises(ConfigError, match="empty"):
        FieldIndex(coloured(np.zeros((0, 3))), 0.1)
