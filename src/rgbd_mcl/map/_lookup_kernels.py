# mypy: ignore-errors
# (numba kernels: typed by numba at compile time; the public wrappers are the typed API)
"""Compiled build and O(1) query of the nearest-point voxel field.

The field covers the map's bounding box plus the radius. It is stored in 4 x 4 x 4 voxel blocks: a
coarse table maps each block to a dense block of 64 int32 entries, or to -1 when no voxel centre of the
block lies within the radius of any map point (most of a room is empty space). Blocks keep memory
proportional to the map's surface and keep the voxels that a camera's points hit close together.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from rgbd_mcl._types import F32, F64, I32, I64
from rgbd_mcl.map._search_kernels import KERNEL_JIT, gap, search_r2, source_stamp

BLOCK = 4  # voxels per block edge; the kernels hard-code the 2-bit shifts below
BLOCK_VOXELS = BLOCK**3


class LookupArrays(NamedTuple):
    """Kernel arrays of the lookup field (the ``kernel_arrays()`` tuple).

    ``coarse`` (cx * cy * cz,) int32, indexed by block (x, y, z) lexicographically, holds the block's id
    (ids follow the blocks' Morton order) or -1;
    ``fine`` (nblocks * 64,) int32 holds, per voxel, the internal index of the map point nearest the voxel
    centre within the build radius, or -1.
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


#: The ``stamp`` field of every ``LookupArrays``: this file and the shared kernels.
STAMP = source_stamp(__file__)


@nb.njit(**KERNEL_JIT)
def find_one(arrays, qx, qy, qz, radius, k, out_idx, out_d2):  # type: ignore[no-untyped-def]
    """At most one internal index: the map point stored for the query's voxel, if closer than radius.

    ``radius`` should not exceed the build radius (points beyond it are never stored); ``k`` >= 1.
    """
    xyz, origin, inv, cdims = arrays.xyz, arrays.origin, arrays.inv_voxel, arrays.cdims
    if k < 1:
        return 0
    qxf, qyf, qzf = np.float32(qx), np.float32(qy), np.float32(qz)
    fx = (float(qxf) - origin[0]) * inv
    fy = (float(qyf) - origin[1]) * inv
    fz = (float(qzf) - origin[2]) * inv
    # one bounds test per axis; also false for NaN
    if not (fx >= 0.0 and fy >= 0.0 and fz >= 0.0 and fx < 4.0 * cdims[0] and fy < 4.0 * cdims[1]
            and fz < 4.0 * cdims[2]):
        return 0
    ix, iy, iz = int(fx), int(fy), int(fz)
    b = arrays.coarse[((ix >> 2) * cdims[1] + (iy >> 2)) * cdims[2] + (iz >> 2)]
    if b < 0:
        return 0
    p = arrays.fine[(b << 6) | ((ix & 3) << 4) | ((iy & 3) << 2) | (iz & 3)]
    if p < 0:
        return 0
    dx, dy, dz = xyz[p, 0] - qxf, xyz[p, 1] - qyf, xyz[p, 2] - qzf
    d2 = dx * dx + dy * dy + dz * dz
    if d2 < search_r2(radius):
        out_idx[0] = p
        out_d2[0] = d2
        return 1
    return 0


@nb.njit(inline="always", cache=True)
def _centre_range(p, r, o, inv, nvox):  # type: ignore[no-untyped-def]
    """Voxels [j0, j1] along one axis whose centre o + (j + 0.5) / inv may lie within r of p (padded by
    a hundredth of a voxel against rounding; callers test the exact distance)."""
    j0 = int(np.ceil((p - r - o) * inv - 0.51))
    j1 = int(np.floor((p + r - o) * inv - 0.49))
    return max(j0, 0), min(j1, nvox - 1)


@nb.njit(nogil=True, cache=True)
def mark_blocks(xyz, origin, voxel, radius, cdims):  # type: ignore[no-untyped-def]
    """1 for every block with a voxel centre within ``radius`` of some point, else 0."""
    mark = np.zeros(cdims[0] * cdims[1] * cdims[2], np.int8)
    r2 = radius * radius
    inv = 1.0 / voxel
    for i in range(xyz.shape[0]):
        p = (float(xyz[i, 0]), float(xyz[i, 1]), float(xyz[i, 2]))
        x0, x1 = _centre_range(p[0], radius, origin[0], inv, BLOCK * cdims[0])
        y0, y1 = _centre_range(p[1], radius, origin[1], inv, BLOCK * cdims[1])
        z0, z1 = _centre_range(p[2], radius, origin[2], inv, BLOCK * cdims[2])
        for bx in range(x0 >> 2, (x1 >> 2) + 1):
            # same centre expressions as splat, so a voxel it fills always lies in a marked block
            gx = gap(p[0], origin[0] + (BLOCK * bx + 0.5) * voxel, origin[0] + (BLOCK * bx + 3.5) * voxel)
            for by in range(y0 >> 2, (y1 >> 2) + 1):
                gy = gap(p[1], origin[1] + (BLOCK * by + 0.5) * voxel, origin[1] + (BLOCK * by + 3.5) * voxel)
                for bz in range(z0 >> 2, (z1 >> 2) + 1):
                    gz = gap(p[2], origin[2] + (BLOCK * bz + 0.5) * voxel,
                             origin[2] + (BLOCK * bz + 3.5) * voxel)
                    if gx * gx + gy * gy + gz * gz < r2:
                        mark[(bx * cdims[1] + by) * cdims[2] + bz] = 1
    return mark


@nb.njit(nogil=True, cache=True)
def splat(xyz, origin, voxel, radius, cdims, coarse, nblocks):  # type: ignore[no-untyped-def]
    """Fill the fine table: each voxel keeps the point nearest its centre (lower index on ties).

    Per point, squared offsets to the voxel centres are tabulated once per axis; each voxel column is
    trimmed to the sphere's chord and reads the coarse table once per block it crosses.
    """
    fine = np.full(nblocks * BLOCK_VOXELS, -1, np.int32)
    r2 = np.float32(radius * radius)
    best = np.full(nblocks * BLOCK_VOXELS, r2, np.float32)  # starting at r^2 also enforces d < R
    nvox = BLOCK * cdims
    span = int(np.ceil(2.0 * radius / voxel)) + 3
    inv = 1.0 / voxel
    ex, ey, ez = np.empty(span, np.float32), np.empty(span, np.float32), np.empty(span, np.float32)
    for i in range(xyz.shape[0]):
        px, py, pz = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        x0, x1 = _centre_range(px, radius, origin[0], inv, nvox[0])
        y0, y1 = _centre_range(py, radius, origin[1], inv, nvox[1])
        z0, z1 = _centre_range(pz, radius, origin[2], inv, nvox[2])
        for j in range(x0, x1 + 1):
            ex[j - x0] = np.float32((origin[0] + (j + 0.5) * voxel - px) ** 2)
        for j in range(y0, y1 + 1):
            ey[j - y0] = np.float32((origin[1] + (j + 0.5) * voxel - py) ** 2)
        for j in range(z0, z1 + 1):
            ez[j - z0] = np.float32((origin[2] + (j + 0.5) * voxel - pz) ** 2)
        for jx in range(x0, x1 + 1):
            for jy in range(y0, y1 + 1):
                exy = ex[jx - x0] + ey[jy - y0]
                if exy >= r2:
                    continue
                za, zb = _centre_range(pz, np.sqrt(r2 - exy), origin[2], inv, nvox[2])
                col = (jx >> 2) * cdims[1] + (jy >> 2)
                s0 = ((jx & 3) << 4) | ((jy & 3) << 2)
                b = -1
                for jz in range(max(za, z0), min(zb, z1) + 1):
                    if b < 0 or (jz & 3) == 0:
                        b = coarse[col * cdims[2] + (jz >> 2)]
                        if b < 0:
                            continue  # unreachable by construction; guards against a stray write
                    d2 = exy + ez[jz - z0]
                    s = (b << 6) | s0 | (jz & 3)
                    # branch-free min; strict, and points come in index order: ties keep the lower
                    old = best[s]
                    best[s] = min(old, d2)
                    fine[s] += (i - fine[s]) * np.int32(d2 < old)
    return fine
