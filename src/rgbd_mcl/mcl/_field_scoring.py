# mypy: ignore-errors
# (numba kernels: typed by numba at compile time; the public wrappers are the typed API)
"""The likelihood kernel's inner loop for the approximate ``field`` index: float32 and a score table.

The sensor model hands the kernel a ``ScoredField`` (the field's arrays and a table of the point term)
in place of the index's arrays; ``_likelihood_kernels`` picks these functions for it at compile time.
Per call, each particle's camera pose is scaled to the field's voxel units in float32
(``field_poses``); per pair, the point is moved with it, its voxel record's cost read (``field_cost``)
and its term looked up in ``table`` at the nearest of ``TABLE_SIZE`` costs over [0, COST_MAX) instead
of an exp and a log. Costs at or above COST_MAX, and points with no record, score the no-match floor.
Against the exact point_term(exp(-cost)) the table is off by at most half a step times the largest
slope, (1 - outlier) / (2 TABLE_DENSITY) < 0.002 per point, and by (1 - outlier) exp(-COST_MAX) /
outlier at the clamp (2e-6 at the default outlier 0.05).
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from rgbd_mcl._types import F32
from rgbd_mcl.map.kernels import FieldArrays, U, field_cost, search_r2, source_stamp
from rgbd_mcl.mcl._kernels import camera_pose

#: Costs at and above this score as no match: exp(-16) = 1.1e-7.
COST_MAX = 16.0
#: Table entries per unit of cost.
TABLE_DENSITY = 256
TABLE_SIZE = int(COST_MAX * TABLE_DENSITY)


class ScoredField(NamedTuple):
    """What the likelihood kernel gets for a field index: its arrays and ``score_table(outlier, use_sum)``."""

    field: FieldArrays
    table: F32  # (TABLE_SIZE + 1,)
    stamp: np.ndarray  # source_stamp() of this file: cached callers recompile when it changes


STAMP = source_stamp(__file__)


def score_table(outlier: float, use_sum: bool) -> F32:
    """point_term(exp(-c)) at c = i / TABLE_DENSITY, i < TABLE_SIZE, then the no-match floor."""
    c = np.arange(TABLE_SIZE, dtype=np.float64) / TABLE_DENSITY
    p = np.append(outlier + (1.0 - outlier) * np.exp(-c), outlier)
    return (p if use_sum else np.log(p)).astype(np.float32)


@nb.njit(nogil=True, cache=True)
def field_poses(arrays, states, T_bc, start, n):  # type: ignore[no-untyped-def]
    """(n, 12) float32: row i the camera pose of particle start + i in voxel units, R / voxel (row-major)
    then (t - origin) / voxel, so that a camera-frame point in metres lands in voxel units."""
    field = arrays.field
    P = np.empty((n, 12), np.float32)
    R, t, Rb, tb = np.empty((3, 3)), np.empty(3), np.empty((3, 3)), np.empty(3)
    inv = field.inv_voxel
    for i in range(n):
        camera_pose(states, start + i, T_bc, R, t, Rb, tb)
        for r in range(3):
            for c in range(3):
                P[i, 3 * r + c] = R[r, c] * inv
            P[i, 9 + r] = (t[r] - field.origin[r]) * inv
    return P


@nb.njit(nogil=True, cache=True, _nrt=False)
def field_score_point(arrays, P, x, y, z, h, s, v, w, radius, inv2c2, out, start, n):  # type: ignore[no-untyped-def]
    """out[start + i] += the table's term for camera-frame point (x, y, z), colour (h, s, v), distance
    weight w (1 / m^2), for the n particles of ``P`` (``field_poses``)."""
    field, table = arrays.field, arrays.table
    coarse, cells, lim = field.coarse, field.cells, field.limits
    cd1, cd2, lx, ly, lz = U(field.cdims[1]), U(field.cdims[2]), lim[0], lim[1], lim[2]
    vox2 = np.float32(field.voxel * field.voxel)
    r2 = np.float32(search_r2(radius) / vox2)
    wv = np.float32(w * vox2)
    c2 = np.float32(inv2c2)
    scale = np.float32(TABLE_DENSITY)
    top = np.float32(TABLE_SIZE)
    for i in range(U(n)):
        fx = P[i, 0] * x + P[i, 1] * y + P[i, 2] * z + P[i, 9]
        fy = P[i, 3] * x + P[i, 4] * y + P[i, 5] * z + P[i, 10]
        fz = P[i, 6] * x + P[i, 7] * y + P[i, 8] * z + P[i, 11]
        c = field_cost(coarse, cells, cd1, cd2, lx, ly, lz, fx, fy, fz, r2, h, s, v, wv, c2) * scale
        c += np.float32(0.5)
        out[U(start) + i] += table[U(min(top, c))]  # inf -> the floor
