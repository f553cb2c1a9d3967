"""Approximate likelihood field: the lookup index laid out for scoring, float32 throughout.

The same blocked voxel field as ``lookup`` (each voxel holds the map point nearest its centre within the
radius, so ``find`` gives the lookup's answers: at most one neighbour, never one at or beyond the
radius), with each voxel's point, in voxel units, and colour stored in place (``_field_kernels``):
scoring a particle-point pair reads one 24-byte record and no point table. The sensor model scores it
in float32 with a precomputed table of log(outlier + (1 - outlier) exp(-cost)) instead of exp and log
(``rgbd_mcl.mcl._field_scoring``). On the 505k-point apartment at R = 8 cm: 211 MiB (lookup 45 MiB).

Its accuracy cost against the exact grid (ATE on the route, SUN3D and a ``sim export`` recording):
``benchmarks/bench_approximate.py``; its speed: ``rgbd-mcl bench threads --index field``; both in the
README.
"""

from __future__ import annotations

import numpy as np

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map._field_kernels import MAX_TABLE_ENTRIES, RECORD, STAMP, FieldArrays, pack_cells
from rgbd_mcl.map._find import find_batch
from rgbd_mcl.map._lookup_kernels import BLOCK, find_one
from rgbd_mcl.map.index import DEFAULT_K, Neighbours, check_queries
from rgbd_mcl.map.lookup import nearest_field
from rgbd_mcl.map.point_map import ColorPointMap

__all__ = ["FieldArrays", "FieldIndex", "find_one"]

#: Bytes per voxel of an occupied block: the point index (for ``find``) and the record.
VOXEL_BYTES = 4 + 4 * RECORD


class FieldIndex:
    """Likelihood field over a ColorPointMap for searches of at most ``radius`` metres.

    Options as :class:`~rgbd_mcl.map.lookup.LookupIndex`: ``voxel`` edge in metres (default
    ``radius / 5``, grown by 25 % steps until the index fits) and ``max_bytes`` (default 512 MiB), the
    bound on :attr:`nbytes`; a voxel costs 28 bytes here against the lookup's 4.
    """

    name = "field"

    def __init__(
        self, point_map: ColorPointMap, radius: float, *, voxel: float | None = None,
        max_bytes: int = 512 << 20,
    ) -> None:
        tables = nearest_field(point_map, radius, voxel, max_bytes, VOXEL_BYTES)
        if max(tables.fine.size * RECORD, tables.coarse.size) > MAX_TABLE_ENTRIES:
            raise ConfigError(f"max_bytes: {max_bytes} lets the field's tables grow past 2^32 entries, beyond their "
                              "32-bit offsets; give at most 16 GiB, or a larger voxel")
        self.radius = float(radius)
        self.point_map = point_map
        self.voxel = tables.voxel
        xyz = np.ascontiguousarray(point_map.xyz[tables.order])
        hsv = np.ascontiguousarray(point_map.hsv[tables.order])
        self._arrays = FieldArrays(
            xyz, hsv, tables.order, tables.origin, tables.voxel, 1.0 / tables.voxel, tables.cdims,
            tables.coarse, tables.fine, STAMP, pack_cells(xyz, hsv, tables.fine, tables.origin, tables.voxel),
            (BLOCK * tables.cdims).astype(np.float32),
        )

    def find(self, points: np.ndarray, k: int = DEFAULT_K) -> Neighbours:
        """For each query (m, 3) metres, at most one map point closer than ``radius`` (counts 0 or 1)."""
        return find_batch(self._arrays, check_queries(points, k), self.radius, k)

    def kernel_arrays(self) -> FieldArrays:
        """``FieldArrays`` in internal (Morton) order, for :func:`find_one` and the sensor model's
        field scoring (``order[i]`` is internal point i's map index)."""
        return self._arrays

    @property
    def nbytes(self) -> int:
        """Bytes held: sorted copies of xyz/hsv, the permutation, the coarse, fine and record tables."""
        a = self._arrays
        return int(sum(x.nbytes for x in (a.xyz, a.hsv, a.order, a.coarse, a.fine, a.cells)))

    def __repr__(self) -> str:
        return f"FieldIndex(n={len(self.point_map)}, radius={self.radius}, voxel={self.voxel:.4g})"
