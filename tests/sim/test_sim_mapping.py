import numpy as np
import pytest

from rgbd_mcl.sim import MapConfig, apartment_map_cached, build_scene_map, mapping_route
from rgbd_mcl.sim.mapping import ordered_map

#: Few keyframes (one per 2 m or half turn) so a map builds in about a second.
SPARSE = MapConfig(min_distance=2.0, min_angle_deg=180.0, stride=8, min_count=1)


def test_ordered_map_keeps_order_with_threads():
    assert list(ordered_map(lambda x: x * x, range(50), workers=3, ahead=4)) == [x * x for x in range(50)]


def test_map_does_not_depend_on_thread_count(apartment):
    route = mapping_route(apartment)
    a = build_scene_map(apartment, route, SPARSE, workers=1)
    b = build_scene_map(apartment, route, SPARSE, workers=2)
    np.testing.assert_array_equal(a.xyz, b.xyz)
    np.testing.assert_array_equal(a.hsv, b.hsv)


def test_map_is_cached_as_npz_keyed_by_its_parameters(tmp_path):
    first = apartment_map_cached(SPARSE, tmp_path)
    assert not first.from_cache and first.path.suffix == ".npz" and first.path.parent == tmp_path
    with np.load(first.path, allow_pickle=False) as data:
        assert set(data.files) == {"xyz", "hsv"}
    again = apartment_map_cached(SPARSE, tmp_path)
    assert again.from_cache and again.path == first.path
    np.testing.assert_array_equal(again.point_map.xyz, first.point_map.xyz)
    other = apartment_map_cached(SPARSE._replace(voxel=0.05), tmp_path)
    assert other.path != first.path and len(other.point_map) < len(first.point_map)
    # a damaged cache file is rebuilt, not trusted
    first.path.write_bytes(b"not a zip")
    rebuilt = apartment_map_cached(SPARSE, tmp_path)
    assert not rebuilt.from_cache
    np.testing.assert_array_equal(rebuilt.point_map.xyz, first.point_map.xyz)


def test_cache_dir_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("RGBD_MCL_CACHE", str(tmp_path / "env"))
    assert apartment_map_cached(SPARSE).path.parent == tmp_path / "env"


def test_sparse_map_lies_on_the_scene(apartment):
    m = apartment_map_cached(SPARSE, use_cache=False).point_map
    assert len(m) > 10_000
    d = apartment.distance_to_surface(m.xyz[:: max(1, len(m) // 5000)])
    assert np.median(d) < 0.005 and np.percentile(d, 95) < 0.03


@pytest.mark.slow
def test_default_apartment_map(tmp_path):
    from rgbd_mcl.sim import apartment_map

    m = apartment_map(cache_dir=tmp_path)
    assert 200_000 < len(m) < 900_000
    lo, hi = m.bounds
    assert lo[2] > -0.1 and hi[2] < 2.6
