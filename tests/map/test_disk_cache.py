"""The on-disk map and index cache: what comes back equals what a fresh read and build give, and any change
to the file, the map or the entry is noticed."""

from __future__ import annotations

import os
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from rgbd_mcl.map import disk_cache
from rgbd_mcl.map.disk_cache import index_cached, read_map_cached
from rgbd_mcl.map.index import INDEX_NAMES, build_index
from rgbd_mcl.map.io import read_map, write_map
from rgbd_mcl.map.point_map import ColorPointMap

RADIUS = 0.08


def surface_map(n: int = 4000, seed: int = 0) -> ColorPointMap:
    """Points on a few planes, like a room's walls and floor, with random colours."""
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(0, 2, (n, 3))
    xyz[: n // 3, 2] = 0.0
    xyz[n // 3: 2 * n // 3, 0] = 0.0
    return ColorPointMap.from_rgb(xyz, rng.random((n, 3)))


def memory_mapped(array: np.ndarray) -> bool:
    return isinstance(array.base, np.memmap)


def same_arrays(a: object, b: object) -> None:
    for field, x in a._asdict().items():  # type: ignore[attr-defined]
        y = getattr(b, field)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), field
        else:
            assert type(x) is type(y) and x == y, field


@pytest.mark.parametrize("name", INDEX_NAMES)
def test_a_cached_index_is_the_index_a_fresh_build_gives(tmp_path: Path, name: str) -> None:
    m = surface_map()
    built = index_cached(name, m, RADIUS, cache_dir=tmp_path, min_points=0)
    loaded = index_cached(name, m, RADIUS, cache_dir=tmp_path, min_points=0)
    fresh = build_index(name, m, RADIUS)
    assert not memory_mapped(built.kernel_arrays().xyz) and memory_mapped(loaded.kernel_arrays().xyz)
    same_arrays(fresh.kernel_arrays(), loaded.kernel_arrays())
    assert vars(fresh).keys() == vars(loaded).keys() and repr(fresh) == repr(loaded)
    queries = m.xyz[::7] + np.float32(0.01)
    for got, want in zip(loaded.find(queries), fresh.find(queries)):
        np.testing.assert_array_equal(got, want)


def test_a_changed_map_or_option_gets_its_own_index(tmp_path: Path) -> None:
    m = surface_map()
    index_cached("grid", m, RADIUS, cache_dir=tmp_path, min_points=0)
    moved = ColorPointMap(m.xyz.copy(), m.hsv)
    moved.xyz[5] += 0.5
    got = index_cached("grid", moved, RADIUS, cache_dir=tmp_path, min_points=0)
    same_arrays(build_index("grid", moved, RADIUS).kernel_arrays(), got.kernel_arrays())
    other = index_cached("grid", m, RADIUS, cache_dir=tmp_path, min_points=0, cell=RADIUS)
    assert other.cell == RADIUS
    assert len(list((tmp_path / "maps").glob("index-grid-*"))) == 3


def test_small_maps_are_not_cached(tmp_path: Path) -> None:
    index_cached("grid", surface_map(), RADIUS, cache_dir=tmp_path)
    assert not (tmp_path / "maps").exists()


def test_a_rewritten_map_file_is_read_again(tmp_path: Path) -> None:
    path = tmp_path / "m.ply"
    write_map(path, surface_map(seed=1))
    first = read_map_cached(path, cache_dir=tmp_path, min_points=0)
    assert memory_mapped(read_map_cached(path, cache_dir=tmp_path, min_points=0).xyz)
    stat = path.stat()
    write_map(tmp_path / "n.ply", surface_map(seed=2))  # same size, other points
    os.replace(tmp_path / "n.ply", path)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # even with the old time kept: a new inode
    second = read_map_cached(path, cache_dir=tmp_path, min_points=0)
    np.testing.assert_array_equal(second.xyz, read_map(path).xyz)
    assert not np.array_equal(first.xyz, second.xyz)
    with path.open("r+b") as f:  # rewritten in place: a new modification time
        f.seek(-12, os.SEEK_END)
        f.write(b"\x00" * 12)
    third = read_map_cached(path, cache_dir=tmp_path, min_points=0)
    np.testing.assert_array_equal(third.xyz, read_map(path).xyz)


def test_the_readers_warnings_are_said_again_on_a_hit(tmp_path: Path) -> None:
    path = tmp_path / "m.npz"
    m = surface_map()
    xyz = m.xyz.astype(np.float64)
    xyz[3] = 1e300  # beyond float32: dropped with a warning
    np.savez(path, xyz=xyz, hsv=m.hsv)
    for _ in range(2):
        with pytest.warns(UserWarning, match="dropped 1 with coordinates beyond"):
            assert len(read_map_cached(path, cache_dir=tmp_path, min_points=0)) == len(m) - 1


def test_a_damaged_entry_is_rebuilt(tmp_path: Path) -> None:
    m = surface_map()
    index_cached("grid", m, RADIUS, cache_dir=tmp_path, min_points=0)
    (entry,) = (tmp_path / "maps").glob("index-grid-*")
    data = (entry / "xyz.npy").read_bytes()
    (entry / "xyz.npy").write_bytes(data[: len(data) // 2])
    again = index_cached("grid", m, RADIUS, cache_dir=tmp_path, min_points=0)
    same_arrays(build_index("grid", m, RADIUS).kernel_arrays(), again.kernel_arrays())


def test_an_unwritable_cache_warns_and_still_answers(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    m = surface_map()
    with pytest.warns(UserWarning, match="cannot write the map cache"):
        index = index_cached("grid", m, RADIUS, cache_dir=blocker, min_points=0)
    same_arrays(build_index("grid", m, RADIUS).kernel_arrays(), index.kernel_arrays())


def test_the_least_recently_used_entries_go_first(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    maps = [surface_map(seed=s) for s in range(3)]
    index_cached("grid", maps[0], RADIUS, cache_dir=tmp_path, min_points=0)
    (entry,) = (tmp_path / "maps").glob("index-grid-*")
    size = sum(f.stat().st_size for f in entry.iterdir())
    os.utime(entry, (1, 1))
    index_cached("grid", maps[1], RADIUS, cache_dir=tmp_path, min_points=0)
    index_cached("grid", maps[0], RADIUS, cache_dir=tmp_path, min_points=0)  # a hit: now the most recent
    monkeypatch.setattr(disk_cache, "MAX_BYTES", int(2.5 * size))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        index_cached("grid", maps[2], RADIUS, cache_dir=tmp_path, min_points=0)
    kept = index_cached("grid", maps[0], RADIUS, cache_dir=tmp_path, min_points=0)
    assert memory_mapped(kept.kernel_arrays().xyz)  # maps[0] kept, maps[1] dropped
    assert len(list((tmp_path / "maps").iterdir())) == 2


def test_a_writer_that_loses_the_race_for_an_entry_says_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Two runs building the same map's index: the other one's entry appears between this one's check and
    its rename (a rename onto a folder that is not empty fails); that is a cache hit to come, not a cache
    that cannot be written."""
    m = surface_map()
    replace = os.replace

    def other_writer_first(src: str, dst: str) -> None:
        shutil.copytree(src, dst)
        replace(src, dst)

    monkeypatch.setattr(disk_cache.os, "replace", other_writer_first)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        index_cached("grid", m, RADIUS, cache_dir=tmp_path, min_points=0)
    monkeypatch.undo()
    (entry,) = (tmp_path / "maps").iterdir()  # no temporary folder left beside it
    assert not entry.name.endswith(".tmp")
    again = index_cached("grid", m, RADIUS, cache_dir=tmp_path, min_points=0)
    assert memory_mapped(again.kernel_arrays().xyz)
