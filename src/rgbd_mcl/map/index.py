"""Neighbour search find(M, p, R, k): one Protocol, three indexes chosen by name.

``find`` answers the paper's eq. (1)-(2): for each query point, the map points closer than ``radius``,
sorted by distance, at most ``k``. The exact indexes (``octree``, ``grid``) agree with a KD-tree;
``lookup`` trades exactness for O(1) time (see its module), and ``field`` is the same approximation laid
out for the sensor model's scoring (see its module).

Kernel contract, used by the fused likelihood kernels of the sensor model: ``kernel_arrays()`` returns a
tuple whose first two items are the index's own copies of the map's xyz (n, 3) float32 and hsv (n, 3)
float32 (in the index's internal order), followed by whatever the index's compiled
``find_one(arrays, qx, qy, qz, radius, k, out_idx, out_d2) -> count`` needs. ``find_one`` writes up to
``k`` internal indices and squared distances, sorted ascending, and returns how many it wrote.
The tuple is a NamedTuple per index (fields ``xyz``, ``hsv``, ``order`` first: ``order[i]`` is internal
point i's map index); ``rgbd_mcl.map._find.find_one`` picks the index's kernel from that class at
compile time, so one cached caller serves every index. Buffers: ``out_idx`` int64 or int32 and
``out_d2`` float32, at least ``k`` long (not checked in compiled code).
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from rgbd_mcl._limits import memory_budget
from rgbd_mcl._types import F32, I64
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.point_map import ColorPointMap

DEFAULT_K = 20


class Neighbours(NamedTuple):
    """Batched result of find: ``indices`` (m, k) into the map, -1 where fewer than k were found;
    ``distances`` (m, k) float32 metres, inf in the padding; ``counts`` (m,)."""

    indices: I64
    distances: F32
    counts: I64


@runtime_checkable
class NeighbourIndex(Protocol):
    """A spatial index over a ColorPointMap, built for one search radius."""

    name: str
    radius: float
    point_map: ColorPointMap

    def find(self, points: np.ndarray, k: int = DEFAULT_K) -> Neighbours:
        """Map points within ``radius`` of each query (m, 3), sorted by distance, at most k."""
        ...

    def kernel_arrays(self) -> tuple[Any, ...]:
        """Arrays for the compiled ``find_one`` (see the module docstring)."""
        ...

    @property
    def nbytes(self) -> int:
        """Memory held by the index itself (not counting the map)."""
        ...


#: Index name -> "module:class"; imported on demand so building one index never compiles the others.
_REGISTRY: dict[str, str] = {
    "grid": "rgbd_mcl.map.grid:GridIndex",
    "octree": "rgbd_mcl.map.octree:OctreeIndex",
    "lookup": "rgbd_mcl.map.lookup:LookupIndex",
    "field": "rgbd_mcl.map.field:FieldIndex",
}
INDEX_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def index_class(name: str) -> Callable[..., NeighbourIndex]:
    if name not in _REGISTRY:
        raise ConfigError(f"index: expected one of {', '.join(INDEX_NAMES)}, got {name!r}")
    module, cls = _REGISTRY[name].split(":")
    return getattr(import_module(module), cls)  # type: ignore[no-any-return]


#: Bytes one map point costs at the peak of building an exact index (sort keys, permutation, sorted copies):
#: 110-117 for the grid at 3e6-1e7 points (benchmarks/bench_map_scale.py), and a third more.
BUILD_BYTES_PER_POINT = 160


def build_index(name: str, point_map: ColorPointMap, radius: float, **options: Any) -> NeighbourIndex:
    """Build the index called ``name`` over ``point_map`` for searches of ``radius`` metres; a map whose
    build would need more than the memory budget is refused before anything is allocated."""
    if not radius > 0:
        raise ConfigError(f"radius: expected a positive search radius in metres, got {radius}")
    if len(point_map) == 0:
        raise ConfigError("map is empty: an index needs at least one point")
    need = len(point_map) * BUILD_BYTES_PER_POINT
    if need > memory_budget():
        raise ConfigError(f"map of {len(point_map):,} points: its {name} index takes about {need:,} bytes to build; "
                          f"more than the memory budget of {memory_budget():,} bytes (--memory-budget; or "
                          "`rgbd-mcl map convert --voxel` to thin the map)")
    return index_class(name)(point_map, radius, **options)


def check_queries(points: np.ndarray, k: int) -> np.ndarray:
    """Validate a batch of query points at the public boundary; returns a contiguous float32 (m, 3)."""
    q = np.ascontiguousarray(points, dtype=np.float32)
    if q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"points: expected shape (m, 3), got {np.shape(points)}")
    if k < 1:
        raise ValueError(f"k: expected at least 1, got {k}")
    return q
