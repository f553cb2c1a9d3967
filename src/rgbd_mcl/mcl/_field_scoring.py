# mypy: ignore-errors
# (numba kernels: typed by numba at compile time; the public wrappers are the typed API)
"""The likelihood kernel's inner loop for the approximate ``field`` index: float32 and a score table.

The sensor model hands the kernel a ``ScoredField`` (the field's arrays and a table of the point term)
in place of the index's arrays; ``_likelihood_kernels`` picks these functions for it at compile time.
Per call, each particle's camera pose is scaled to the field's voxel units in float32
(``field_poses``); per pair, the point is moved with it into its voxel (``voxel_of``), the voxel's
record read (``record_of``), its cost taken (``record_cost``) and its term looked up in ``table`` at the
nearest of ``TABLE_SIZE`` costs over [0, COST_MAX) instead of an exp and a log.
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
    RECORD,
    U32,
    FieldArrays,
    record_cost,
    record_of,
    scalar_load,
    search_r2,
    source_stamp,
    stack_array,
    voxel_of,
)
from rgbd_mcl.mcl._kernels import camera_pose

#: Costs at and above this score as no match: exp(-16) = 1.1e-7.
COST_MAX = 16.0
#: Table entries per unit of cost.
TABLE_DENSITY = 256
TABLE_SIZE = int(COST_MAX * TABLE_DENSITY)
#: Particles one pass over the points scores together (their sums and one point's positions, slots,
#: records and table entries on the stack: 14 kB).
BLOCK = 256
#: Floats of a block's records (``record_of``), one row of BLOCK per field of the record.
BLOCK_RECORDS = RECORD * BLOCK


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


@nb.njit(nogil=True, cache=True, _nrt=False)
def field_score_points(arrays, P, pts, hsv, inv2s2, radius, inv2c2, out, start, n):  # type: ignore[no-untyped-def]
    """out[start + i] += the table's terms of the camera-frame points ``pts`` (m, 3), colours ``hsv``
    (m, 3) and distance weights ``inv2s2`` (m,) (1 / m^2) for the n particles of ``P`` (``field_poses``).

    BLOCK particles at a time, each point for the whole block: the block's sums live on the stack, which
    no argument can alias (a sum in ``out`` kept the loops scalar, 1.9x slower). Each particle still adds
    its points in order, from 0: the sums are bit for bit the same. A point is scored in four loops over
    the block: where each particle puts it (vector), its voxel's record (scalar loads), the cost's table
    entry (vector), the entry added (scalar loads). One loop of all four ran as vector gathers, which on
    this project's machine took 1.6x the time of the loads (at 200 particles a call and at 10,000).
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
    fx, fy, fz = stack_array(BLOCK, np.float32), stack_array(BLOCK, np.float32), stack_array(BLOCK, np.float32)
    slot, voxel, entry = stack_array(BLOCK, U32), stack_array(BLOCK, U32), stack_array(BLOCK, U32)
    inside = stack_array(BLOCK, np.bool_)
    rec = stack_array(BLOCK_RECORDS, np.float32)
    mx, my, mz = rec[:BLOCK], rec[BLOCK:2 * BLOCK], rec[2 * BLOCK:3 * BLOCK]
    mh, ms, mv = rec[3 * BLOCK:4 * BLOCK], rec[4 * BLOCK:5 * BLOCK], rec[5 * BLOCK:]
    for first in range(0, n, BLOCK):
        m = min(BLOCK, n - first)
        r00, r01, r02, r10, r11, r12 = P[0, first:], P[1, first:], P[2, first:], P[3, first:], P[4, first:], P[5, first:]
        r20, r21, r22, tx, ty, tz = P[6, first:], P[7, first:], P[8, first:], P[9, first:], P[10, first:], P[11, first:]
        for i in range(m):
            acc[i] = 0.0
        for j in range(pts.shape[0]):
            x, y, z, h, s, v = pts[j, 0], pts[j, 1], pts[j, 2], hsv[j, 0], hsv[j, 1], hsv[j, 2]
            wv = np.float32(inv2s2[j] * vox2)
            for i in range(m):
                fx[i] = r00[i] * x + r01[i] * y + r02[i] * z + tx[i]
                fy[i] = r10[i] * x + r11[i] * y + r12[i] * z + ty[i]
                fz[i] = r20[i] * x + r21[i] * y + r22[i] * z + tz[i]
                slot[i], voxel[i], inside[i] = voxel_of(cd1, cd2, lx, ly, lz, fx[i], fy[i], fz[i])
            for i in range(m):
                mx[i], my[i], mz[i], mh[i], ms[i], mv[i] = record_of(coarse, cells, slot[i], voxel[i], inside[i])
            for i in range(m):
                c = record_cost(mx[i], my[i], mz[i], mh[i], ms[i], mv[i], fx[i], fy[i], fz[i], r2, h, s, v, wv,
                                c2) * scale
                entry[i] = U32(min(top, c + np.float32(0.5)))  # inf -> the floor
            for i in range(m):
                acc[i] += scalar_load(table, entry[i])
        for i in range(m):
            out[start + first + i] += acc[i]
