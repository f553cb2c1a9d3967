"""Approximate O(1) neighbour search: a voxel field of precomputed nearest points.

Each voxel of edge ``voxel`` over the map's bounding box (plus ``radius``) stores the map point nearest
to the voxel's centre, if one is within ``radius``. A query reads its voxel's point and returns it when
the point is closer than ``radius`` to the query itself, so ``find`` gives at most one neighbour (count
0 or 1) and never one at or beyond the radius. The point is usually, not always, the query's true
nearest: its distance exceeds the true nearest's by at most ``voxel * sqrt(3)``, and a query within the
radius of some point gets nothing when the point stored for its voxel is farther than the radius.

Measured on ``sim.apartment_map()`` (505k points, 2 cm) with the benchmark's particle-filter queries,
R = 8 cm: the returned point is the true nearest (equal distance) for this fraction of the queries that
have a neighbour, and some point is returned for this fraction of them (none is ever beyond R):

    voxel   nearest   found   MB    build s (2 loaded cores)   query ns (kernel)
    1.0 cm  0.82      0.99    135   5.2                        12
    1.25 cm 0.77      0.99     77   3.1                        11
    1.6 cm  0.71      0.99     47   1.7    <- default, R / 5   12
    2.0 cm  0.61      0.98     32   1.0                        12
    2.5 cm  0.55      0.96     25   0.6                        12

(On the benchmark's synthetic apartment, whose points sit on an exact 2 cm lattice, a 2 cm voxel
aliases with the lattice: 0.43 nearest.)

``tests/map/test_index_lookup.py`` asserts the exact properties (within the radius, true distance) on
every cloud and a nearest fraction of at least ``MIN_NEAREST_FRACTION`` on a small surface cloud.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rgbd_mcl._types import F64, I32, I64
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map._find import find_batch
from rgbd_mcl.map._lookup_kernels import (
    BLOCK,
    BLOCK_VOXELS,
    STAMP,
    LookupArrays,
    find_one,
    mark_blocks,
    splat,
)
from rgbd_mcl.map._octree_kernels import morton_codes
from rgbd_mcl.map.index import DEFAULT_K, Neighbours, check_queries
from rgbd_mcl.map.point_map import ColorPointMap

__all__ = ["LookupArrays", "LookupIndex", "NearestField", "find_one", "nearest_field"]

#: Default voxel edge as a fraction of the radius, before growing it to fit ``max_bytes`` (see above).
DEFAULT_VOXEL_FRACTION = 0.2
#: Each retry grows the voxel by this factor until the index fits its memory bound.
_GROWTH = 1.25
#: The nearest fraction the tests assert on a small 2 cm surface cloud with the default voxel.
MIN_NEAREST_FRACTION = 0.6


#: Bytes per map point the index holds beside its tables: sorted xyz and hsv (float32) and the permutation.
POINT_BYTES = 12 + 12 + 8


class NearestField(NamedTuple):
    """The blocked nearest-point field of :func:`nearest_field` (see ``LookupArrays`` for the tables)."""

    origin: F64
    voxel: float
    cdims: I64
    coarse: I32
    fine: I32
    order: I64  # Morton order of the points: internal -> original map index


def nearest_field(
    point_map: ColorPointMap, radius: float, voxel: float | None, max_bytes: int, voxel_bytes: int = 4,
) -> NearestField:
    """Build the field with the smallest voxel (from ``voxel``, default ``radius / 5``, up by 25 % steps)
    whose memory, at ``voxel_bytes`` per voxel of the occupied blocks plus ``POINT_BYTES`` per point, fits
    ``max_bytes``. The arguments are checked here for both indexes built on it (lookup, field)."""
    if not radius > 0:
        raise ConfigError(f"radius: expected a positive search radius in metres, got {radius}")
    if len(point_map) == 0:
        raise ConfigError("map is empty: an index needs at least one point")
    voxel = float(radius) * DEFAULT_VOXEL_FRACTION if voxel is None else float(voxel)
    if not voxel > 0:
        raise ConfigError(f"voxel: expected a positive voxel edge in metres, got {voxel}")
    n = len(point_map)
    points_bytes = n * POINT_BYTES
    if points_bytes >= max_bytes:
        raise ConfigError(f"max_bytes: {max_bytes} cannot even hold the map's {n} points")
    lo, hi = point_map.bounds
    origin = lo.astype(np.float64) - radius
    extent = hi.astype(np.float64) + radius - origin
    xyz64 = point_map.xyz.astype(np.float64)
    while True:
        cdims = np.ceil(extent / (voxel * BLOCK)).astype(np.int64) + 1
        coarse_bytes = 4 * float(np.prod(cdims.astype(np.float64)))
        if coarse_bytes + points_bytes < max_bytes:
            mark = mark_blocks(xyz64, origin, voxel, radius, cdims)
            nblocks = int(mark.sum(dtype=np.int64))
            if coarse_bytes + points_bytes + voxel_bytes * BLOCK_VOXELS * nblocks <= max_bytes:
                break
        if voxel > extent.max():  # one block holds the whole map: nothing left to shrink
            raise ConfigError(f"max_bytes: {max_bytes} is too small for a voxel field over this map")
        voxel *= _GROWTH

    # blocks numbered, and points sorted, in Morton order: the blocks around a point (its splat at
    # build time, a camera's queries at run time) are then close together in memory
    marked = np.flatnonzero(mark)
    bijk = np.stack(np.unravel_index(marked, tuple(cdims)), axis=1)
    coarse = np.full(mark.shape[0], -1, np.int32)
    coarse[marked[np.argsort(morton_codes(bijk), kind="stable")]] = np.arange(nblocks, dtype=np.int32)
    ijk = np.clip(np.floor((xyz64 - origin) / voxel).astype(np.int64), 0, BLOCK * cdims - 1)
    order = np.argsort(morton_codes(ijk), kind="stable")
    fine = splat(xyz64[order], origin, voxel, radius, cdims, coarse, nblocks)
    return NearestField(origin, voxel, cdims, coarse, fine, order.astype(np.int64))


class LookupIndex:
    """Nearest-point voxel field over a ColorPointMap for searches of at most ``radius`` metres.

    Options: ``voxel`` edge in metres (default ``radius / 5``; grown by 25 % steps until the index
    fits), and ``max_bytes`` (default 256 MiB), the bound on :attr:`nbytes`, sorted point copies
    included. Build time grows as 1 / voxel^3 (every point writes the voxels within the radius).
    """

    name = "lookup"

    def __init__(
        self, point_map: ColorPointMap, radius: float, *, voxel: float | None = None,
        max_bytes: int = 256 << 20,
    ) -> None:
        tables = nearest_field(point_map, radius, voxel, max_bytes)
        self.radius = float(radius)
        self.point_map = point_map
        self.voxel = tables.voxel
        self._arrays = LookupArrays(
            np.ascontiguousarray(point_map.xyz[tables.order]), np.ascontiguousarray(point_map.hsv[tables.order]),
            tables.order, tables.origin, tables.voxel, 1.0 / tables.voxel, tables.cdims, tables.coarse,
            tables.fine, STAMP,
        )

    def find(self, points: np.ndarray, k: int = DEFAULT_K) -> Neighbours:
        """For each query (m, 3) metres, at most one map point closer than ``radius`` (counts 0 or 1)."""
        return find_batch(self._arrays, check_queries(points, k), self.radius, k)

    def kernel_arrays(self) -> LookupArrays:
        """``LookupArrays(xyz, hsv, order, origin, voxel, inv_voxel, cdims, coarse, fine, stamp)``,
        internal (Morton) order, for :func:`find_one` (``order[i]`` is internal point i's map index)."""
        return self._arrays

    @property
    def nbytes(self) -> int:
        """Bytes held: sorted copies of xyz/hsv, the permutation, the coarse and fine tables."""
        a = self._arrays
        return int(sum(x.nbytes for x in (a.xyz, a.hsv, a.order, a.coarse, a.fine)))

    def __repr__(self) -> str:
        return f"LookupIndex(n={len(self.point_map)}, radius={self.radius}, voxel={self.voxel:.4g})"
