"""Large maps and their indexes kept on disk as ``.npy`` files and memory-mapped back, so a ten-million-point
map starts in a fraction of a second instead of the ~10 s that decoding it and building its grid take.

Two caches under ``cache_root()/maps`` (``$RGBD_MCL_CACHE``, else ``~/.cache/rgbd-mcl``):

- a **map file**'s points, keyed on the file's resolved path, size, modification time and inode (as
  Python keys its ``.pyc`` files; ``os.replace`` and every rewrite change one of them) and the read options;
  the reader's warnings are kept with it and said again on every hit;
- an **index**, keyed on a hash of the map's own points (so a map rotated to another up axis, or one not
  read from a file, gets its own entry), the index's name, radius and options, and the source of its
  module and of every kernel (a code change starts afresh).

Entries are written to a temporary folder and renamed, so a crash never leaves half an entry; an entry
that cannot be read is rebuilt. Arrays come back copy-on-write (``mmap_mode="c"``): pages are read from the
page cache as queries touch them and shared between processes, and the compiled kernels see ordinary
writable arrays (no second compilation). Maps below ``MIN_POINTS`` are read and indexed in about a second
and are not cached, so the folder holds only maps that are slow to start. The folder keeps at most ``MAX_BYTES``, dropping the least recently used entries first.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import os
import shutil
import tempfile
import time
import warnings
from importlib import import_module
from pathlib import Path
from typing import Any

import numpy as np

from rgbd_mcl._cache import cache_root, kernel_source_hash
from rgbd_mcl.map.index import NeighbourIndex, build_index, index_class
from rgbd_mcl.map.point_map import ColorPointMap

#: Maps with fewer points are read and indexed directly (the 505k-point apartment's grid: 1.0-2.0 s in
#: `localize`; 10^6 points: 0.5 s to read and 2.0 s to index, benchmarks/bench_map_scale.py).
MIN_POINTS = 1_000_000
#: Most bytes the cache folder keeps (a 10^7-point map and its grid take 0.58 GB: 232 MB and 349 MB).
MAX_BYTES = 8 << 30
#: Bumped when an entry's layout changes.
FORMAT = 1


def cache_folder(cache_dir: str | os.PathLike[str] | None = None) -> Path:
    return (Path(cache_dir) if cache_dir is not None else cache_root()) / "maps"


def read_map_cached(
    path: str | os.PathLike[str], *, allow_no_color: bool = False, drop_non_finite: bool = False,
    cache_dir: str | os.PathLike[str] | None = None, min_points: int = MIN_POINTS,
) -> ColorPointMap:
    """``rgbd_mcl.map.io.read_map``, memory-mapped from the cache when the file is unchanged since it was
    last read; maps of fewer than ``min_points`` points are not kept."""
    from rgbd_mcl.map.io import read_map

    p = Path(path)
    try:
        info = p.stat()
    except OSError:
        return read_map(p, allow_no_color=allow_no_color, drop_non_finite=drop_non_finite)  # its own message
    key = _digest({"format": FORMAT, "kind": "map", "path": str(p.resolve()), "size": info.st_size,
                   "mtime_ns": info.st_mtime_ns, "inode": info.st_ino, "allow_no_color": allow_no_color,
                   "drop_non_finite": drop_non_finite})
    entry = cache_folder(cache_dir) / f"map-{key}"
    hit = _load(entry)
    if hit is not None:
        arrays, meta = hit
        for message in meta.get("warnings", []):
            warnings.warn(message, stacklevel=2)
        return ColorPointMap(arrays["xyz"], arrays["hsv"])
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        point_map = read_map(p, allow_no_color=allow_no_color, drop_non_finite=drop_non_finite)
    for w in said:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if len(point_map) >= min_points:
        _store(entry, {"xyz": point_map.xyz, "hsv": point_map.hsv},
               {"source": str(p), "points": len(point_map), "warnings": [str(w.message) for w in said]})
    return point_map


def index_cached(
    name: str, point_map: ColorPointMap, radius: float, *, cache_dir: str | os.PathLike[str] | None = None,
    min_points: int = MIN_POINTS, **options: Any,
) -> NeighbourIndex:
    """``build_index(name, point_map, radius, **options)``, memory-mapped from the cache when this map's
    index was built before with the same code; maps of fewer than ``min_points`` points are built directly."""
    if len(point_map) < min_points:
        return build_index(name, point_map, radius, **options)
    cls = index_class(name)
    digest = hashlib.sha1(memoryview(point_map.xyz).cast("B"))
    digest.update(memoryview(point_map.hsv).cast("B"))
    key = _digest({"format": FORMAT, "kind": "index", "map": digest.hexdigest(), "name": name,
                   "radius": float(radius), "options": options, "code": _code_hash(cls)})
    entry = cache_folder(cache_dir) / f"index-{name}-{key}"
    hit = _load(entry)
    if hit is not None:
        arrays, meta = hit
        try:
            return _restore(cls, point_map, arrays, meta)
        except (KeyError, TypeError, ValueError):
            pass  # written by another layout: rebuilt below
    index = build_index(name, point_map, radius, **options)
    kernel_arrays = index.kernel_arrays()
    fields = kernel_arrays._asdict()  # type: ignore[attr-defined]
    _store(entry, {k: v for k, v in fields.items() if isinstance(v, np.ndarray)}, {
        "points": len(point_map),
        "arrays_class": [type(kernel_arrays).__module__, type(kernel_arrays).__qualname__],
        "scalars": {k: v for k, v in fields.items() if not isinstance(v, np.ndarray)},
        "attributes": {k: v for k, v in vars(index).items() if k not in ("point_map", "_arrays")},
    })
    return index


def _restore(cls: Any, point_map: ColorPointMap, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Any:
    """An index object around cached arrays, as its constructor would have left it."""
    if meta["points"] != len(point_map):
        raise ValueError("a different map")
    index = cls.__new__(cls)
    index.__dict__.update(meta["attributes"])
    index.point_map = point_map
    fields = {**arrays, **meta["scalars"]}
    module, name = meta["arrays_class"]
    arrays_class = getattr(import_module(module), name)
    index._arrays = arrays_class(**{f: fields[f] for f in arrays_class._fields})
    return index


def _code_hash(cls: Any) -> str:
    return kernel_source_hash() + hashlib.sha1(Path(inspect.getfile(cls)).read_bytes()).hexdigest()[:16]


def _digest(description: dict[str, Any]) -> str:
    return hashlib.sha1(json.dumps(description, sort_keys=True, default=str).encode()).hexdigest()[:20]


def _load(entry: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]] | None:
    """The entry's arrays (copy-on-write memory maps) and metadata; None when missing or unreadable."""
    try:
        meta = json.loads((entry / "meta.json").read_text())
        arrays = {name: np.asarray(np.load(entry / f"{name}.npy", mmap_mode="c", allow_pickle=False))
                  for name in meta["arrays"]}
        os.utime(entry)  # recently used: kept longest
    except (OSError, ValueError, KeyError, TypeError, EOFError):
        return None
    return arrays, meta


def _store(entry: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Write an entry atomically (a temporary folder renamed), then trim the folder; a cache that cannot be
    written only costs the next run its speed, so it warns instead of failing."""
    folder = entry.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=entry.name + ".", suffix=".tmp", dir=folder))
        try:
            for name, array in arrays.items():
                np.save(tmp / f"{name}.npy", np.ascontiguousarray(array), allow_pickle=False)
            (tmp / "meta.json").write_text(json.dumps({**meta, "arrays": sorted(arrays)}))
            try:
                os.replace(tmp, entry)
            except OSError:
                if not entry.is_dir():
                    raise
                shutil.rmtree(tmp, ignore_errors=True)  # another process wrote the same entry meanwhile
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    except OSError as e:
        why = "a file, not a folder" if Path(folder).is_file() else e.strerror or e
        warnings.warn(f"cannot write the map cache {folder}: {why}; the next run reads and indexes the map again",
                      stacklevel=3)
        return
    _trim(folder, MAX_BYTES)


def _trim(folder: Path, limit: int) -> None:
    """Drop least recently used entries (and temporary folders over an hour old) beyond ``limit`` bytes."""
    entries = []
    for child in folder.iterdir():
        try:
            size = sum(f.stat().st_size for f in child.iterdir())
            entries.append((child.stat().st_mtime, size, child))
        except OSError:
            continue
    total = sum(size for _, size, _ in entries)
    for mtime, size, child in sorted(entries):
        stale = child.name.endswith(".tmp") and time.time() - mtime > 3600
        if total > limit or stale:
            shutil.rmtree(child, ignore_errors=True)
            total -= size
