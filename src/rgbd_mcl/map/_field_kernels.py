# mypy: ignore-errors
# (numba kernels: typed by numba at compile time; the public wrappers are the typed API)
"""Compiled query of the likelihood field: the lookup field with each voxel's point stored in place.

The blocks and the per-voxel nearest point are the lookup index's (``_lookup_kernels``, whose
``find_one`` the field shares). The field adds ``cells``, one record per voxel of the occupied blocks:
the point's x, y, z in voxel units from ``origin`` and its h, s, v, all float32 (24 bytes). A scoring
query, already in voxel units (the particle's pose is scaled once per call, not per pair), reads the
coarse table and one record: no indirection through a point index, no metres-to-voxel arithmetic.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from rgbd_mcl._types import F32, F64, I32, I64
from rgbd_mcl.map._search_kernels import scalar_load, source_stamp

#: Floats per record: x, y, z (voxel units), h, s, v.
RECORD = 6
U32 = np.uint32
#: Entries the field's tables may hold (``cells``' floats, ``coarse``'s blocks): ``record_of``'s offsets are uint32.
MAX_TABLE_ENTRIES = 1 << 32


class FieldArrays(NamedTuple):
    """Kernel arrays of the likelihood field (the ``kernel_arrays()`` tuple).

    The first ten fields are ``LookupArrays``' (the lookup's ``find_one`` reads them by name);
    ``cells`` (nblocks * 64 * RECORD,) float32 holds, per voxel, point ``fine[voxel]`` in voxel units
    from ``origin`` and its colour, NaN where ``fine`` is -1 (flat: the record's offset is then a
    constant multiple of the voxel's); ``limits`` (3,) float32 is voxels per axis.
    """

    xyz: F32
    hsv: F32
    order: I64  # internal -> original map index
    origin: F64  # (3,) metres, corner of voxel (0, 0, 0)
    voxel: float  # voxel edge, metres
    inv_voxel: float
    cdims: I64  # (3,) blocks per axis
    coarse: I32
    fine: I32
    stamp: np.ndarray  # source_stamp(): recompiles cached callers when a kernel changes
    cells: F32
    limits: F32


#: The ``stamp`` field of every ``FieldArrays``: this file, the lookup's kernels and the shared ones.
STAMP = source_stamp(__file__, __file__.replace("_field_kernels", "_lookup_kernels"))


def pack_cells(xyz: F32, hsv: F32, fine: I32, origin: F64, voxel: float) -> F32:
    """The ``cells`` records of the points ``fine`` names (internal order), flat (len(fine) * RECORD,)."""
    cells = np.full((fine.shape[0], RECORD), np.nan, np.float32)
    hit = fine >= 0
    p = fine[hit]
    cells[hit, :3] = (xyz[p].astype(np.float64) - origin) / voxel
    cells[hit, 3:] = hsv[p]
    return cells.reshape(-1)


@nb.njit(inline="always", nogil=True, cache=True)
def voxel_of(cd1, cd2, lx, ly, lz, fx, fy, fz):  # type: ignore[no-untyped-def]
    """Where (fx, fy, fz), voxel units, finds its record: the slot of its block in ``coarse``, its voxel
    within the block (0-63) and whether it lies in the field at all (outside: voxel 0 of slot 0, an
    entry that exists). Branch-free, so that a loop over particles of it vectorises; the tables' sizes
    come as plain arguments (``cdims[1:]`` as uint32, ``limits``) that the loop keeps in registers, and
    the offsets are 32-bit unsigned (FieldIndex keeps the records below 2^32 floats), which spares
    numba's wrap-around code."""
    inside = (fx >= 0) & (fy >= 0) & (fz >= 0) & (fx < lx) & (fy < ly) & (fz < lz)  # false for NaN
    zero = np.float32(0.0)
    ix, iy, iz = U32(fx if inside else zero), U32(fy if inside else zero), U32(fz if inside else zero)
    slot = ((ix >> U32(2)) * cd1 + (iy >> U32(2))) * cd2 + (iz >> U32(2))
    return slot, ((ix & U32(3)) << U32(4)) | ((iy & U32(3)) << U32(2)) | (iz & U32(3)), inside


@nb.njit(inline="always", nogil=True, cache=True)
def record_of(coarse, cells, slot, voxel, inside):  # type: ignore[no-untyped-def]
    """The record (x, y, z in voxel units, h, s, v) of ``voxel_of``'s answer, x NaN where the field holds
    no point there (an empty voxel's own record, or outside the field, or an empty block). Scalar loads
    (``scalar_load``): the scoring loop reads records in a loop of their own, beside the vector loops
    that place the points and score them."""
    b = scalar_load(coarse, slot)
    hit = inside & (b >= 0)
    p = U32(RECORD) * ((U32(b if hit else 0) << U32(6)) | voxel)
    x = scalar_load(cells, p) if hit else np.float32(np.nan)
    return (x, scalar_load(cells, p + U32(1)), scalar_load(cells, p + U32(2)), scalar_load(cells, p + U32(3)),
            scalar_load(cells, p + U32(4)), scalar_load(cells, p + U32(5)))


@nb.njit(inline="always", nogil=True, cache=True)
def record_cost(mx, my, mz, mh, ms, mv, fx, fy, fz, r2, h, s, v, w, inv2c2):  # type: ignore[no-untyped-def]
    """``match_cost`` (``_search_kernels``) of the record (mx .. mv) for the point (fx, fy, fz), voxel units,
    and its colour, float32: d2 w + c^2 inv2c2 with d2 in voxels^2 (so ``w`` and ``r2`` are scaled by
    voxel^2), or inf when the record's point is not closer than sqrt(r2) or there is none (NaN);
    colour is skipped when inv2c2 is 0. Branch-free: a loop over particles of it vectorises."""
    dx, dy, dz = mx - fx, my - fy, mz - fz
    d2 = dx * dx + dy * dy + dz * dz
    e = d2 * w
    if inv2c2 > 0:
        dh = abs(h - mh)
        dh = np.float32(2.0) * min(dh, np.float32(1.0) - dh) * min(s, ms)
        ds, dv = s - ms, v - mv
        e += (dh * dh + ds * ds + dv * dv) * inv2c2
    return e if d2 < r2 else np.float32(np.inf)  # false for NaN
