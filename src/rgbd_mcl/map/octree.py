"""Exact neighbour search on an octree, the structure of the paper (section III-A, [39]).

A linear octree: points sorted by their 63-bit Morton code over the map's bounding cube, nodes stored in
depth-first preorder with tight bounding boxes and skip links (see ``_octree_kernels``). Leaves hold at
most ``bucket`` points (or any number of points sharing one finest cell). Build is O(n log n) (the
sort); a search walks the node array once, skipping every subtree whose box is beyond the radius (or,
for k <= 4, beyond the k-th distance found so far), so it visits O(log n) nodes plus the leaves the
sphere touches. Unlike the grid, one octree serves any search radius at the same memory and speed.
"""

from __future__ import annotations

import numpy as np

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map._find import find_batch
from rgbd_mcl.map._octree_kernels import MORTON_BITS, STAMP, OctreeArrays, build, find_one, morton_codes
from rgbd_mcl.map.index import DEFAULT_K, Neighbours, check_queries
from rgbd_mcl.map.point_map import ColorPointMap

__all__ = ["OctreeArrays", "OctreeIndex", "find_one"]

#: Leaf capacity: 24-48 measured fastest on 2 cm surface maps at R = 8 cm (12: 1.3x slower).
DEFAULT_BUCKET = 32


class OctreeIndex:
    """Linear octree over a ColorPointMap; ``radius`` metres is the default search radius.

    Option: ``bucket``, the most points in a leaf (default 32).
    """

    name = "octree"

    def __init__(self, point_map: ColorPointMap, radius: float, *, bucket: int = DEFAULT_BUCKET) -> None:
        if not radius > 0:
            raise ConfigError(f"radius: expected a positive search radius in metres, got {radius}")
        if len(point_map) == 0:
            raise ConfigError("map is empty: an index needs at least one point")
        if bucket < 1:
            raise ConfigError(f"bucket: expected at least 1 point per leaf, got {bucket}")
        self.radius = float(radius)
        self.point_map = point_map
        self.bucket = int(bucket)

        lo, hi = point_map.bounds
        origin = lo.astype(np.float64)
        side = max(float(np.max(hi.astype(np.float64) - origin)), 1e-9)  # one cube, so cells are cubes
        scale = (1 << MORTON_BITS) / side
        cells = np.floor((point_map.xyz.astype(np.float64) - origin) * scale).astype(np.int64)
        cells = np.clip(cells, 0, (1 << MORTON_BITS) - 1)
        codes = morton_codes(cells)
        order = np.argsort(codes, kind="stable")
        xyz = np.ascontiguousarray(point_map.xyz[order])
        boxes, nodes = build(codes[order], xyz, self.bucket)
        self._arrays = OctreeArrays(xyz, np.ascontiguousarray(point_map.hsv[order]), order.astype(np.int64),
                                    boxes, nodes, STAMP)

    def find(self, points: np.ndarray, k: int = DEFAULT_K) -> Neighbours:
        """Map points within ``radius`` of each query (m, 3) metres, nearest first (ties by map index)."""
        return find_batch(self._arrays, check_queries(points, k), self.radius, k)

    def kernel_arrays(self) -> OctreeArrays:
        """``OctreeArrays(xyz, hsv, order, boxes, nodes, stamp)``, internal (Morton) order, for
        :func:`find_one` (``order[i]`` is internal point i's map index)."""
        return self._arrays

    @property
    def n_nodes(self) -> int:
        return int(self._arrays.nodes.shape[0])

    @property
    def nbytes(self) -> int:
        """Bytes held: sorted copies of xyz/hsv, the permutation and the node arrays."""
        a = self._arrays
        return int(sum(x.nbytes for x in (a.xyz, a.hsv, a.order, a.boxes, a.nodes)))

    def __repr__(self) -> str:
        return f"OctreeIndex(n={len(self.point_map)}, radius={self.radius}, nodes={self.n_nodes})"
