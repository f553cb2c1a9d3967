"""Free floor space of a z-up map: where a wheeled robot can stand, for global initialisation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from rgbd_mcl._types import F64, Bool
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.point_map import ColorPointMap


@dataclass(frozen=True)
class FreeSpace:
    """A 2D grid of free cells: ``free`` (rows = y, cols = x), ``origin`` (x, y) of cell (0, 0), metres;
    ``floor_z`` the floor's height (m), where a ground robot's base stands."""

    free: Bool
    origin: F64
    resolution: float
    floor_z: float = 0.0

    @classmethod
    def from_map(
        cls, point_map: ColorPointMap, resolution: float = 0.1, robot_radius: float = 0.2,
        floor_band: float = 0.05, robot_height: float = 1.5,
    ) -> FreeSpace:
        """Cells where the floor was seen and nothing stands between the floor and ``robot_height``,
        shrunk by ``robot_radius``. The floor height is the most common low z of the map."""
        xyz = point_map.xyz.astype(np.float64)
        z = xyz[:, 2]
        hist, edges = np.histogram(z, bins=np.arange(z.min(), z.min() + 1.0 + 0.02, 0.02))
        floor_z = edges[np.argmax(hist)] + 0.01
        origin = xyz[:, :2].min(axis=0)
        cells = np.floor((xyz[:, :2] - origin) / resolution).astype(np.int64)
        shape = tuple(cells.max(axis=0)[::-1] + 1)
        floor = np.zeros(shape, bool)
        blocked = np.zeros(shape, bool)
        on_floor = np.abs(z - floor_z) < floor_band
        obstacle = (z > floor_z + floor_band) & (z < floor_z + robot_height)
        floor[cells[on_floor, 1], cells[on_floor, 0]] = True
        blocked[cells[obstacle, 1], cells[obstacle, 0]] = True
        floor = ndimage.binary_closing(floor, iterations=1)
        grow = int(np.ceil(robot_radius / resolution))
        blocked = ndimage.binary_dilation(blocked, iterations=grow) if grow else blocked
        free = floor & ~blocked
        if not free.any():
            raise ConfigError("map: found no free floor space (is the map z-up, with its floor seen?)")
        return cls(free, origin, resolution, float(floor_z))

    @property
    def area(self) -> float:
        return float(self.free.sum()) * self.resolution**2

    def contains(self, xy: F64) -> Bool:
        """Whether each (x, y) row of ``xy`` (n, 2) lies in a free cell."""
        c = np.floor((np.asarray(xy) - self.origin) / self.resolution).astype(np.int64)
        inside = (c[:, 0] >= 0) & (c[:, 1] >= 0) & (c[:, 0] < self.free.shape[1]) & (c[:, 1] < self.free.shape[0])
        out = np.zeros(len(c), bool)
        out[inside] = self.free[c[inside, 1], c[inside, 0]]
        return out

    def sample(self, n: int, rng: np.random.Generator) -> F64:
        """n positions (n, 2) drawn uniformly over the free area."""
        rows, cols = np.nonzero(self.free)
        pick = rng.integers(0, rows.size, n)
        jitter = rng.random((n, 2))
        return self.origin + (np.stack([cols[pick], rows[pick]], axis=1) + jitter) * self.resolution
