"""Exact neighbour search on a uniform grid: the fastest exact ``find`` for one fixed radius.

Points are sorted by cell (x, y, z lexicographic), so the cells of one (x, y) column that the sphere's
z extent covers are one contiguous run of points. With a cell edge of R a query reads at most 3 x 3 such
runs (5 x 5 with R/2; columns farther than R are skipped), and returns at once when its half-cell is
flagged far from every map point. Cell starts live in a dense table while it (and the flags) fit
``max_table_bytes``, otherwise in a hash table of the occupied cells only: memory O(n), slower queries.
Results equal a float32 brute force bit for bit (see ``tests/map/test_index.py``).
"""

from __future__ import annotations

import numpy as np

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map._find import find_batch
from rgbd_mcl.map._grid_kernels import NEAR_SPLIT, PAD, STAMP, GridArrays, build_hash, find_one, near_bits
from rgbd_mcl.map.index import DEFAULT_K, Neighbours, check_queries
from rgbd_mcl.map.point_map import ColorPointMap

__all__ = ["GridArrays", "GridIndex", "find_one"]

#: Cell edges tried, as fractions of the radius, when none is given: the first whose dense table fits.
#: On the 2 cm apartment map R/2 makes the likelihood's ``best_match`` ~12 % faster than R (``find``
#: alone is ~15 % slower: 5 x 5 runs instead of 3 x 3); R keeps larger maps dense.
DEFAULT_CELL_FRACTIONS = (0.5, 1.0)


class GridIndex:
    """Uniform grid over a ColorPointMap for searches of ``radius`` metres.

    Options: ``cell`` edge in metres (default R/2, or R where the dense table of R/2 would not fit;
    any positive size is exact, the speed is best between R/2 and R), and ``max_table_bytes`` (default 64 MiB), the most the dense start table and its
    far-flags may take before the grid switches to a hash table of occupied cells. :attr:`mode` says
    which ("dense" or "hash"); :attr:`nbytes` what it holds.
    """

    name = "grid"

    def __init__(
        self, point_map: ColorPointMap, radius: float, *, cell: float | None = None,
        max_table_bytes: int = 64 << 20,
    ) -> None:
        if not radius > 0:
            raise ConfigError(f"radius: expected a positive search radius in metres, got {radius}")
        if len(point_map) == 0:
            raise ConfigError("map is empty: an index needs at least one point")
        if len(point_map) >= 2**31:
            raise ConfigError("map too large: cell runs are int32 offsets")
        lo, hi = point_map.bounds
        origin = lo.astype(np.float64)
        if cell is None:
            for fraction in DEFAULT_CELL_FRACTIONS:
                cell = float(radius) * fraction
                if _dense_bytes(_dims(origin, hi, cell)) <= max_table_bytes:
                    break
        cell = float(cell)  # type: ignore[arg-type]
        if not cell > 0:
            raise ConfigError(f"cell: expected a positive cell edge in metres, got {cell}")
        self.radius = float(radius)
        self.point_map = point_map
        self.cell = cell

        dims = _dims(origin, hi, cell)
        if np.prod(dims.astype(np.float64)) >= 2.0**62:
            raise ConfigError(f"cell: {cell} m gives too many cells over the map's bounding box")
        ijk = np.floor((point_map.xyz.astype(np.float64) - origin) / cell).astype(np.int64)
        ijk = np.clip(ijk, 0, dims - 1)  # float rounding at the max corner
        keys = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        ncells = int(np.prod(dims))

        if _dense_bytes(dims) <= max_table_bytes:
            self.mode = "dense"
            counts = np.bincount(keys, minlength=ncells)
            starts = np.zeros(ncells + 1, np.int32)
            np.cumsum(counts, out=starts[1:])
            # near bits on half-cells: occupied ones from the points, then dilated by the radius
            fine = np.clip(np.floor((point_map.xyz.astype(np.float64) - origin) * (NEAR_SPLIT / cell)),
                           0, NEAR_SPLIT * dims - 1).astype(np.int64)
            fdims = NEAR_SPLIT * dims
            occupied = np.unique((fine[:, 0] * fdims[1] + fine[:, 1]) * fdims[2] + fine[:, 2])
            near = near_bits(occupied, fdims, cell / NEAR_SPLIT, self.radius * (1.0 + PAD))
            hkeys, hruns = np.full(1, -1, np.int64), np.zeros((1, 2), np.int32)
        else:
            self.mode = "hash"
            occupied, first = np.unique(keys, return_index=True)
            ends = np.append(first[1:], len(keys))
            cap = 1 << int(np.ceil(np.log2(2 * len(occupied) + 1)))
            hkeys, hruns = build_hash(occupied, first.astype(np.int32), ends.astype(np.int32), cap)
            starts, near = np.zeros(0, np.int32), np.zeros(0, np.uint8)
        self._arrays = GridArrays(
            np.ascontiguousarray(point_map.xyz[order]), np.ascontiguousarray(point_map.hsv[order]),
            order.astype(np.int64), origin, cell, self.radius, dims, starts, near, hkeys, hruns, STAMP,
        )

    def find(self, points: np.ndarray, k: int = DEFAULT_K) -> Neighbours:
        """Map points within ``radius`` of each query (m, 3) metres, nearest first (ties by map index)."""
        return find_batch(self._arrays, check_queries(points, k), self.radius, k)

    def kernel_arrays(self) -> GridArrays:
        """The :class:`GridArrays` tuple, points in internal order (``order[i]`` is internal point i's map
        index), for :func:`find_one` and ``best_match``."""
        return self._arrays

    @property
    def nbytes(self) -> int:
        """Bytes held: sorted copies of xyz/hsv, the permutation, the cell table and far-flags."""
        a = self._arrays
        return int(sum(x.nbytes for x in (a.xyz, a.hsv, a.order, a.starts, a.near, a.hkeys, a.hruns)))

    def __repr__(self) -> str:
        return f"GridIndex(n={len(self.point_map)}, radius={self.radius}, cell={self.cell}, {self.mode})"


def _dims(origin: np.ndarray, hi: np.ndarray, cell: float) -> np.ndarray:
    """Cells per axis covering [origin, hi] with edge ``cell``."""
    return np.asarray(np.floor((hi.astype(np.float64) - origin) / cell), np.int64) + 1


def _dense_bytes(dims: np.ndarray) -> float:
    """Bytes of the dense start table and its far-flags (float: no overflow on absurd grids)."""
    ncells = float(np.prod(dims.astype(np.float64)))
    return (ncells + 1) * 4 + ncells * NEAR_SPLIT**3 / 8
