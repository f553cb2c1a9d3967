# mypy: ignore-errors
# (numba kernels: typed by numba at compile time; the public wrappers are the typed API)
"""The likelihood kernel's inner loop for the approximate ``field`` index: float32 and a score table.

The sensor model hands the kernel a ``ScoredField`` (the field's arrays and a table of the point term)
in place of the index's arrays; ``_likelihood_kernels`` picks these functions for it at compile time.
Per call, each particle's camera pose is scaled to the field's voxel units in float32
(``field_poses``); per pair, the point is moved with it, its voxel record's cost read (``field_cost``,
branch-free, so that the loop over a block of particles runs as vector gathers) and its term looked up
in ``table`` at the nearest of ``TABLE_SIZE`` costs over [0, COST_MAX) instead of an exp and a log.
Costs at or above COST_MAX, and points with no record, score the no-match floor.
Against the exact point_term(exp(-cost)) the table is off by at most half a step times the largest
slope, (1 - outlier) / (2 TABLE_DENSITY) < 0.002 per point, and by (1 - outlier) exp(-COST_MAX) /
outlier at the clamp (2e-6 at the default outlier 0.05).
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from rgbd_mcl._types import F32
from rgbd_mcl.map.kernels import (
    U32,
    FieldArrays,
    field_cost,
    prefetch_block,
    prefetch_slot,
    search_r2,
    source_stamp,
    stack_array,
)
from rgbd_mcl.mcl._kernels import camera_pose

#: Costs at and above this score as no match: exp(-16) = 1.1e-7.
COST_MAX = 16.0
#: Table entries per unit of cost.
TABLE_DENSITY = 256
TABLE_SIZE = int(COST_MAX * TABLE_DENSITY)
#: Particles one pass over the points scores together (their sums on the stack: 2 kB).
BLOCK = 256
#: Particles of a BLOCK, spread over it, whose reads for the next points are prefetched (in one run at
#: 200 particles a call, 1 gave 0.82x the time of none, 2 0.74x, 4 0.68x, 8 0.67x).
SCOUTS = 4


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
    """(12, n) float32: column i the camera pose of particle start + i in voxel units, R / voxel
    (row-major) then (t - origin) / voxel, so that a camera-frame point in metres lands in voxel units.
    A row per entry: the scoring loop reads each one contiguously over the particles."""
    field = arrays.field
    P = np.empty((12, n), np.float32)
    R, t, Rb, tb = np.empty((3, 3)), np.empty(3), np.empty((3, 3)), np.empty(3)
    inv = field.inv_voxel
    for i in range(n):
        camera_pose(states, start + i, T_bc, R, t, Rb, tb)
        for r in range(3):
            for c in range(3):
                P[3 * r + c, i] = R[r, c] * inv
            P[9 + r, i] = (t[r] - field.origin[r]) * inv
    return P


@nb.njit(inline="always", nogil=True, cache=True)
def _moved(P, i, pts, j):  # type: ignore[no-untyped-def]
    """Camera-frame point j of ``pts`` in voxel units by column i of ``P`` (``field_poses``): for the
    scouts. The particle loop states the same sums over row slices of ``P``; indexing ``P`` there, as
    here, kept it scalar (1.7x the time of a 200-particle call)."""
    x, y, z = pts[j, 0], pts[j, 1], pts[j, 2]
    return (P[0, i] * x + P[1, i] * y + P[2, i] * z + P[9, i], P[3, i] * x + P[4, i] * y + P[5, i] * z + P[10, i],
            P[6, i] * x + P[7, i] * y + P[8, i] * z + P[11, i])


@nb.njit(nogil=True, cache=True, _nrt=False)
def field_score_points(arrays, P, pts, hsv, inv2s2, radius, inv2c2, out, start, n):  # type: ignore[no-untyped-def]
    """out[start + i] += the table's terms of the camera-frame points ``pts`` (m, 3), colours ``hsv``
    (m, 3) and distance weights ``inv2s2`` (m,) (1 / m^2) for the n particles of ``P`` (``field_poses``).

    BLOCK particles at a time, each point for the whole block: the block's sums live on the stack, which
    no argument can alias, so the particle loop vectorises (a sum in ``out`` kept it scalar, 1.9x
    slower). Each particle still adds its points in order, from 0: the sums are bit for bit the same.
    While a point scores, SCOUTS particles spread over the BLOCK move the next point into the field,
    and the field's 64-voxel blocks they land in (and the coarse entries of the point after) are asked
    of the caches: a set that tracks scores a point in a few field blocks, whose first reads were misses
    the vector loop waited on (a call of 100-200 particles took 0.71-0.91x the time, of 10,000 0.88x).
    """
    field, table = arrays.field, arrays.table
    coarse, cells, lim = field.coarse, field.cells, field.limits
    cd1, cd2, lx, ly, lz = U32(field.cdims[1]), U32(field.cdims[2]), lim[0], lim[1], lim[2]
    vox2 = np.float32(field.voxel * field.voxel)
    r2 = np.float32(search_r2(radius) / vox2)
    c2 = np.float32(inv2c2)
    scale = np.float32(TABLE_DENSITY)
    top = np.float32(TABLE_SIZE)
    acc = stack_array(BLOCK, np.float64)
    npts = pts.shape[0]
    for first in range(0, n, BLOCK):
        m = min(BLOCK, n - first)
        r00, r01, r02, r10, r11, r12 = P[0, first:], P[1, first:], P[2, first:], P[3, first:], P[4, first:], P[5, first:]
        r20, r21, r22, tx, ty, tz = P[6, first:], P[7, first:], P[8, first:], P[9, first:], P[10, first:], P[11, first:]
        for i in range(m):
            acc[i] = 0.0
        for j in range(npts):
            x, y, z, h, s, v = pts[j, 0], pts[j, 1], pts[j, 2], hsv[j, 0], hsv[j, 1], hsv[j, 2]
            for scout in range(SCOUTS):  # what the next points will read, asked for while this one scores
                i = first + scout * m // SCOUTS
                if j + 2 < npts:
                    gx, gy, gz = _moved(P, i, pts, j + 2)
                    prefetch_slot(coarse, cd1, cd2, lx, ly, lz, gx, gy, gz)
                if j + 1 < npts:
                    gx, gy, gz = _moved(P, i, pts, j + 1)
                    prefetch_block(coarse, cells, cd1, cd2, lx, ly, lz, gx, gy, gz)
            wv = np.float32(inv2s2[j] * vox2)
            for i in range(m):
                fx = r00[i] * x + r01[i] * y + r02[i] * z + tx[i]
                fy = r10[i] * x + r11[i] * y + r12[i] * z + ty[i]
                fz = r20[i] * x + r21[i] * y + r22[i] * z + tz[i]
                c = field_cost(coarse, cells, cd1, cd2, lx, ly, lz, fx, fy, fz, r2, h, s, v, wv, c2) * scale
                acc[i] += table[U32(min(top, c + np.float32(0.5)))]  # inf -> the floor
        for i in range(m):
            out[start + first + i] += acc[i]
