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
from rgbd_mcl.map._search_kernels import prefetch, source_stamp

#: Floats per record: x, y, z (voxel units), h, s, v.
RECORD = 6
#: Floats of one block's records (4 x 4 x 4 voxels) and of one 64-byte cache line.
BLOCK_FLOATS, LINE_FLOATS = 64 * RECORD, 16
U32 = np.uint32
#: Entries the field's tables may hold (``cells``' floats, ``coarse``'s blocks): ``field_cost``'s offsets are uint32.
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
def _inside(lx, ly, lz, fx, fy, fz):  # type: ignore[no-untyped-def]
    """(fx, fy, fz), voxel units, lies in the field (false for NaN); bitwise: no branch."""
    return (fx >= 0) & (fy >= 0) & (fz >= 0) & (fx < lx) & (fy < ly) & (fz < lz)


@nb.njit(inline="always", nogil=True, cache=True)
def _block_slot(cd1, cd2, ix, iy, iz):  # type: ignore[no-untyped-def]
    """Where voxel (ix, iy, iz) finds its block in ``coarse``."""
    return ((ix >> U32(2)) * cd1 + (iy >> U32(2))) * cd2 + (iz >> U32(2))


@nb.njit(inline="always", nogil=True, cache=True)
def prefetch_slot(coarse, cd1, cd2, lx, ly, lz, fx, fy, fz):  # type: ignore[no-untyped-def]
    """Ask the caches for the coarse entry of (fx, fy, fz), voxel units: what ``prefetch_block`` reads."""
    if _inside(lx, ly, lz, fx, fy, fz):
        prefetch(coarse, _block_slot(cd1, cd2, U32(fx), U32(fy), U32(fz)))


@nb.njit(inline="always", nogil=True, cache=True)
def prefetch_block(coarse, cells, cd1, cd2, lx, ly, lz, fx, fy, fz):  # type: ignore[no-untyped-def]
    """Ask the caches for every record of the block holding (fx, fy, fz), voxel units (24 lines, 1.5 kB):
    the particles of a set that tracks score a point in a few blocks, each record a miss otherwise."""
    if _inside(lx, ly, lz, fx, fy, fz):
        b = coarse[_block_slot(cd1, cd2, U32(fx), U32(fy), U32(fz))]
        if b >= 0:
            first = U32(BLOCK_FLOATS) * U32(b)
            for q in range(0, BLOCK_FLOATS, LINE_FLOATS):
                prefetch(cells, first + U32(q))


@nb.njit(inline="always", nogil=True, cache=True)
def field_cost(coarse, cells, cd1, cd2, lx, ly, lz, fx, fy, fz, r2, h, s, v, w, inv2c2):  # type: ignore[no-untyped-def]
    """``match_cost`` (``_search_kernels``) of the point stored for the voxel of (fx, fy, fz), voxel units,
    float32: d2 w + c^2 inv2c2 with d2 in voxels^2 (so ``w`` and ``r2`` are scaled by voxel^2), or inf
    when that point is not closer than sqrt(r2) or there is none; colour is skipped when inv2c2 is 0.

    Branch-free: a query outside the field or in an empty block reads voxel 0 of block 0 and is masked
    after, so that a loop over particles of it vectorises (gathers; ``_field_scoring``). The tables come
    as plain arguments (``coarse``, flat ``cells``, ``cdims[1:]`` as uint32, ``limits``) so that a
    caller's loop keeps them in registers; indices are 32-bit unsigned (FieldIndex keeps the records
    below 2^32 floats), which spares numba's wrap-around code and fits eight to a gather.
    """
    inside = _inside(lx, ly, lz, fx, fy, fz)
    zero = np.float32(0.0)
    ix, iy, iz = U32(fx if inside else zero), U32(fy if inside else zero), U32(fz if inside else zero)
    b = coarse[_block_slot(cd1, cd2, ix, iy, iz)]
    hit = inside & (b >= 0)
    block = U32(b) if hit else U32(0)
    p = U32(RECORD) * ((block << U32(6)) | ((ix & U32(3)) << U32(4)) | ((iy & U32(3)) << U32(2)) | (iz & U32(3)))
    dx, dy, dz = cells[p] - fx, cells[p + U32(1)] - fy, cells[p + U32(2)] - fz
    d2 = dx * dx + dy * dy + dz * dz
    e = d2 * w
    if inv2c2 > 0:
        mh, ms, mv = cells[p + U32(3)], cells[p + U32(4)], cells[p + U32(5)]
        dh = abs(h - mh)
        dh = np.float32(2.0) * min(dh, np.float32(1.0) - dh) * min(s, ms)
        ds, dv = s - ms, v - mv
        e += (dh * dh + ds * ds + dv * dv) * inv2c2
    return e if hit & (d2 < r2) else np.float32(np.inf)  # d2 < r2 is also false for an empty voxel's NaN
