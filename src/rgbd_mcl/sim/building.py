"""A building-sized map: the simulated apartment repeated over the storeys of a block of flats.

Maps from scanners reach tens of millions of points; this gives the index, the cache and the limits a map
of that size whose unit at the origin is the apartment itself, so any recording of the apartment (``sim
export``) localizes in it unchanged. Every unit is the same flat, as in a real block: global localization
in it is ambiguous by construction, tracking is not.
"""

from __future__ import annotations

import numpy as np

from rgbd_mcl.map.point_map import ColorPointMap

#: Storey height in metres (floor to floor) and the gap between neighbouring units' bounding boxes.
FLOOR_HEIGHT = 3.0
UNIT_GAP = 0.5


def building_map(unit: ColorPointMap, floors: int, units_per_floor: int) -> ColorPointMap:
    """``floors`` storeys of ``units_per_floor`` copies of ``unit`` side by side along x, unit (0, 0) where
    ``unit`` is; points ordered unit by unit (storey-major)."""
    if floors < 1 or units_per_floor < 1:
        raise ValueError(f"floors and units_per_floor: expected at least 1, got {floors} and {units_per_floor}")
    lo, hi = unit.bounds
    step_x = float(hi[0] - lo[0]) + UNIT_GAP
    offsets = np.array([(u * step_x, 0.0, f * FLOOR_HEIGHT) for f in range(floors) for u in range(units_per_floor)],
                       np.float32)
    n = len(unit)
    xyz = np.empty((n * len(offsets), 3), np.float32)
    for i, offset in enumerate(offsets):
        np.add(unit.xyz, offset, out=xyz[i * n:(i + 1) * n])
    return ColorPointMap(xyz, np.tile(unit.hsv, (len(offsets), 1)))
