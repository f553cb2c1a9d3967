# mypy: ignore-errors
# (numba kernels: typed by numba at compile time; the public wrappers are the typed API)
"""Compiled search over a uniform grid whose cells hold contiguous runs of the sorted points.

Points are sorted lexicographically by cell (x, then y, then z), so the cells of one (x, y) column that
the search sphere's z extent covers are one contiguous run: a query reads one run per column (3 x 3
columns with a cell edge of R, 5 x 5 with R/2). Cell starts come from a dense offset table, or from an
open-addressing hash table of the occupied cells when the dense table would be too large. In dense mode
a bit per half-cell says whether any map point lies within the build radius of it; queries in a
half-cell without it (far from every surface, a third to a half of a particle filter's) return at once.

``best_match`` answers the likelihood's question (the least match cost among the k nearest) without
sorting: it reads cells outward from the query's own only while they can still hold a better match.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from rgbd_mcl._types import F32, F64, I32, I64, U8
from rgbd_mcl.map._search_kernels import (
    HIST,
    KERNEL_JIT,
    SCRATCH,
    STREAM_K,
    U,
    best_of,
    finish,
    flat_view,
    gap,
    match_cost,
    scan_run,
    search_r2,
    source_stamp,
    stack_array,
)

#: Relative margin on the radius when choosing cells, far above float32 rounding of squared distances.
PAD = 1e-5
#: Near-bit cells per grid cell edge: finer bits reject more far queries at 8x the bits per halving.
NEAR_SPLIT = 2
_HASH_MUL = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing: odd constant near 2^64 / golden ratio


class GridArrays(NamedTuple):
    """Kernel arrays of a grid (the ``kernel_arrays()`` tuple).

    ``starts`` is the dense table (ncells + 1,) of run offsets and ``near`` the packed bits of the
    half-cells, both empty in hash mode; ``hkeys`` (cap,) holds occupied linear cell keys (-1 empty)
    and ``hruns`` (cap, 2) their [start, end) runs.
    """

    xyz: F32
    hsv: F32
    order: I64  # internal -> original map index
    origin: F64  # (3,) metres, corner of cell (0, 0, 0)
    cell: float  # cell edge, metres
    radius: float  # build radius: ``near`` is valid for searches up to it
    dims: I64  # (3,) cells per axis
    starts: I32
    near: U8
    hkeys: I64
    hruns: I32
    stamp: np.ndarray  # source_stamp(): recompiles cached callers when a kernel changes


#: The ``stamp`` field of every ``GridArrays``: this file and the shared kernels.
STAMP = source_stamp(__file__)


@nb.njit(inline="always", nogil=True, cache=True)
def _hash_slot(key, mask):  # type: ignore[no-untyped-def]
    return np.int64((np.uint64(key) * _HASH_MUL) >> np.uint64(20)) & mask


@nb.njit(inline="always", nogil=True, cache=True)
def _hash_run(hkeys, hruns, key):  # type: ignore[no-untyped-def]
    mask = hkeys.shape[0] - 1
    s = _hash_slot(key, mask)
    while True:
        h = hkeys[s]
        if h == key:
            return hruns[s, 0], hruns[s, 1]
        if h < 0:
            return 0, 0
        s = (s + 1) & mask


@nb.njit(inline="always", nogil=True, cache=True)
def _axis_cells(q, r, o, inv, ncell):  # type: ignore[no-untyped-def]
    """Cells [c0, c1] along one axis touched by [q - r, q + r]; c0 > c1 when outside (or q is NaN)."""
    f0 = (q - r - o) * inv
    f1 = (q + r - o) * inv
    if not (f1 >= 0.0 and f0 < ncell):
        return 1, 0
    return int(np.floor(max(f0, 0.0))), int(np.floor(min(f1, ncell - 1.0)))


@nb.njit(inline="always", nogil=True, cache=True)
def _far(near, origin, cell, dims, x, y, z):  # type: ignore[no-untyped-def]
    """True when the query's half-cell has no map point within the build radius."""
    inv = NEAR_SPLIT / cell
    return _far_at(near, dims, (x - origin[0]) * inv, (y - origin[1]) * inv, (z - origin[2]) * inv)


@nb.njit(inline="always", nogil=True, cache=True)
def _far_at(near, dims, cx, cy, cz):  # type: ignore[no-untyped-def]
    """``_far`` at (cx, cy, cz), the query in units of near-bit cells from the grid's origin."""
    nx, ny, nz = NEAR_SPLIT * dims[0], NEAR_SPLIT * dims[1], NEAR_SPLIT * dims[2]
    if not (cx >= 0.0 and cy >= 0.0 and cz >= 0.0 and cx < nx and cy < ny and cz < nz):
        return False  # outside the grid: the bits say nothing there
    c = U((int(cx) * ny + int(cy)) * nz + int(cz))
    return ((near[c >> U(3)] >> (c & U(7))) & U(1)) == U(0)


@nb.njit(**KERNEL_JIT)
def find_one(arrays, qx, qy, qz, radius, k, out_idx, out_d2):  # type: ignore[no-untyped-def]
    """Up to k internal indices within ``radius`` of (qx, qy, qz), sorted by (d^2, original index)."""
    order, origin, cell, dims = arrays.order, arrays.origin, arrays.cell, arrays.dims
    starts, hkeys, hruns = arrays.starts, arrays.hkeys, arrays.hruns
    flat = flat_view(arrays.xyz)  # 1-d indexing needs no stride multiply
    if k < 1:
        return 0
    dense = starts.shape[0] > 0
    r2 = search_r2(radius)
    qxf, qyf, qzf = np.float32(qx), np.float32(qy), np.float32(qz)
    # cell arithmetic in float64 with a padded radius: conservative, never drops a border cell
    x, y, z = float(qxf), float(qyf), float(qzf)
    rp = float(radius) * (1.0 + PAD)
    inv = 1.0 / cell
    nx, ny, nz = dims[0], dims[1], dims[2]
    x0, x1 = _axis_cells(x, rp, origin[0], inv, nx)
    y0, y1 = _axis_cells(y, rp, origin[1], inv, ny)
    z0, z1 = _axis_cells(z, rp, origin[2], inv, nz)
    if x0 > x1 or y0 > y1 or z0 > z1:
        return 0
    if dense and radius <= arrays.radius and _far(arrays.near, origin, cell, dims, x, y, z):
        return 0
    stream = k <= STREAM_K or k > SCRATCH // 2
    sd, sd2 = stack_array(SCRATCH, np.float32), stack_array(SCRATCH, np.float32)
    si, si2 = stack_array(SCRATCH, np.int64), stack_array(SCRATCH, np.int64)
    bk, hist = stack_array(SCRATCH, np.uint8), stack_array(HIST, np.int64)
    n, thr = 0, r2  # streaming: count held, acceptance bound (d2 < thr)
    m, bound = 0, np.nextafter(r2, np.float32(0.0))  # scratch: count held, bound (d2 <= bound)
    rp2 = rp * rp
    # the query's own column first: in streaming mode its points set a tight bound for the others
    cx = min(max(int(np.floor((x - origin[0]) * inv)), x0), x1)
    cy = min(max(int(np.floor((y - origin[1]) * inv)), y0), y1)
    for ix in range(x0 - 1, x1 + 1):
        for iy in range(y0, y1 + 1):
            if ix < x0:  # the first pass stands for the centre column
                if iy > y0:
                    break
                jx, jy = cx, cy
            elif ix == cx and iy == cy:
                continue
            else:
                jx, jy = ix, iy
            lo = origin[0] + jx * cell
            gx = gap(x, lo, lo + cell)
            lo = origin[1] + jy * cell
            gy = gap(y, lo, lo + cell)
            g2 = gx * gx + gy * gy
            if g2 > rp2 or g2 > float(thr if stream else bound) * (1.0 + 4 * PAD):
                continue  # column outside the sphere, or beyond the current k-th neighbour
            base = (jx * ny + jy) * nz
            if dense:
                n, thr, m, bound = scan_run(flat, order, starts[base + z0], starts[base + z1 + 1], qxf, qyf,
                                         qzf, stream, k, out_idx, out_d2, n, thr, sd, si, bk, m, bound,
                                         sd2, si2, hist)
            else:
                for iz in range(z0, z1 + 1):
                    s, e = _hash_run(hkeys, hruns, base + iz)
                    n, thr, m, bound = scan_run(flat, order, s, e, qxf, qyf, qzf, stream, k, out_idx, out_d2,
                                             n, thr, sd, si, bk, m, bound, sd2, si2, hist)
    if stream:
        return n
    return finish(sd, si, bk, m, k, bound, order, sd2, si2, hist, out_idx, out_d2)


#: Absolute slack (metres) on cell gaps when pruning: far above the float64 rounding of cell bounds.
SLACK = 1e-9
#: best_match handles cells down to R / SPAN_MAX (at most 7 x 7 x 7 cells); finer grids take the plain path.
SPAN_MAX = 3
AXIS_CELLS = 2 * SPAN_MAX + 1
#: Squared distances best_match keeps of the points it reads, to rank its answer without reading again.
SEEN = 256


@nb.njit(inline="always", nogil=True, cache=True)
def _shrunk(g):  # type: ignore[no-untyped-def]
    """A lower bound of g^2 for a computed gap g: less SLACK (a point may lie a rounding error outside its
    cell) and the float32 margin of squared distances."""
    g = max(g - SLACK, 0.0)
    return g * g * (1.0 - 4 * PAD)


@nb.njit(inline="always", nogil=True, cache=True)
def _axis_by_gap(u, c, ncell, cell, rp2, cells, gaps):  # type: ignore[no-untyped-def]
    """The cells along one axis (inside [0, ncell)) whose gap from a query at fraction u of cell c is
    within the padded radius (squared: rp2), nearest first, into ``cells``, and a lower bound of each
    one's squared gap (shrunk by SLACK and the float32 margin) into ``gaps``; returns how many.

    With f = min(u, 1 - u) the gaps are (j - 1 + f) cells on the nearer side and (j - f) on the other,
    j = 1, 2, ...: the two sides interleave, so the order needs no comparisons (merging the two sides by
    comparing mispredicted on every query). Rounding is monotone, so the computed gaps keep that
    order: the first one past the radius ends the list, and the callers may stop at the first cell too
    far for their bound."""
    cells[U(0)], gaps[U(0)] = c, 0.0
    n = 1
    step = -1 if u <= 0.5 else 1  # towards the nearer side
    f = u if u <= 0.5 else 1.0 - u  # fraction of a cell to it (1 - u is exact: Sterbenz)
    for j in range(1, SPAN_MAX + 1):
        g2 = _shrunk((j - 1 + f) * cell)
        if g2 > rp2:
            break
        cj = c + step * j
        if cj >= 0 and cj < ncell:
            cells[U(n)], gaps[U(n)] = cj, g2
            n += 1
        g2 = _shrunk((j - f) * cell)
        if g2 > rp2:
            break
        cj = c - step * j
        if cj >= 0 and cj < ncell:
            cells[U(n)], gaps[U(n)] = cj, g2
            n += 1
    return n


@nb.njit(inline="always", nogil=True, cache=True)
def _best_in(flat, map_hsv, order, s, e, qx, qy, qz, r2, h, sat, v, w, inv2c2, best, best_d2, best_key, seen,
             m):  # type: ignore[no-untyped-def]
    """Fold the run [s, e) into the lexicographic minimum (cost, d^2, map index) of the points within R;
    every squared distance also goes to ``seen`` while it has room (m counts them, past its size too)."""
    i = U(s)
    while i < U(e):
        p = U(3) * i
        dx, dy, dz = flat[p] - qx, flat[p + U(1)] - qy, flat[p + U(2)] - qz
        d2 = dx * dx + dy * dy + dz * dz
        seen[U(min(m, SEEN - 1))] = d2
        m += 1
        if d2 < r2 and float(d2 * w) <= best:  # cost >= d2 w: most candidates stop here
            c = match_cost(map_hsv, i, h, sat, v, d2, w, inv2c2)
            if c < best or (c == best and (d2 < best_d2 or (d2 == best_d2 and order[i] < best_key))):
                best, best_d2, best_key = c, d2, order[i]
        i += U(1)
    return best, best_d2, best_key, m


@nb.njit(inline="always", nogil=True, cache=True)
def _count_before(flat, order, s, e, qx, qy, qz, best_d2, best_key):  # type: ignore[no-untyped-def]
    """Points of the run [s, e) before (best_d2, best_key) in (d^2, map index) order."""
    n = 0
    i = U(s)
    while i < U(e):
        p = U(3) * i
        dx, dy, dz = flat[p] - qx, flat[p + U(1)] - qy, flat[p + U(2)] - qz
        d2 = dx * dx + dy * dy + dz * dz
        n += (d2 < best_d2) | ((d2 == best_d2) & (order[i] < best_key))
        i += U(1)
    return n


@nb.njit(**KERNEL_JIT)
def best_match(arrays, qx, qy, qz, radius, k, h, s, v, w, inv2c2, out_idx, out_d2):  # type: ignore[no-untyped-def]
    """min of ``match_cost`` over the k nearest map points within ``radius`` (inf when none): the value
    ``best_of(find_one(...))`` gives, bit for bit, without sorting the neighbours.

    The query's own cell comes first; a neighbouring cell is read only while its gap alone costs no
    more than the best match so far, so a query next to a well-matching surface reads a cell or two.
    The best match c* (ties towards the smaller (d^2, map index)) is the answer iff it ranks among the k
    nearest: the points nearer than c* are counted among the distances kept while reading (or in a second
    pass when those overflow or tie; not at all when at most k points were read), and when k or more are
    (rare) the sorted search decides. Dense mode; hash mode, cells finer than R / SPAN_MAX and queries
    outside the grid take the plain path.
    """
    order, origin, cell, dims, starts = arrays.order, arrays.origin, arrays.cell, arrays.dims, arrays.starts
    flat = flat_view(arrays.xyz)
    map_hsv = arrays.hsv
    if k < 1:
        return np.inf
    qxf, qyf, qzf = np.float32(qx), np.float32(qy), np.float32(qz)
    x, y, z = float(qxf), float(qyf), float(qzf)
    inv = 1.0 / cell
    nx, ny, nz = dims[0], dims[1], dims[2]
    fx, fy, fz = (x - origin[0]) * inv, (y - origin[1]) * inv, (z - origin[2]) * inv
    inside = fx >= 0.0 and fy >= 0.0 and fz >= 0.0 and fx < nx and fy < ny and fz < nz
    rp = float(radius) * (1.0 + PAD)
    span = int(np.ceil(rp * inv))
    if starts.shape[0] == 0 or not radius <= arrays.radius or not inside or span > SPAN_MAX:
        n = find_one(arrays, qx, qy, qz, radius, k, out_idx, out_d2)
        return best_of(map_hsv, out_idx, out_d2, n, h, s, v, w, inv2c2)
    # the near-bit cell from the grid fractions times NEAR_SPLIT (a power of two: no second division); it
    # differs from _far's only within a rounding error of a bit-cell border, where either bit holds (PAD)
    if _far_at(arrays.near, dims, fx * NEAR_SPLIT, fy * NEAR_SPLIT, fz * NEAR_SPLIT):
        return np.inf
    cx, cy, cz = int(fx), int(fy), int(fz)
    # per axis, the cells by their gap: the loops below visit the nearest cells first and stop at the
    # first one that is too far, as every later one is farther along that axis
    jx, jy, jz = (stack_array(AXIS_CELLS, np.int64), stack_array(AXIS_CELLS, np.int64),
                  stack_array(AXIS_CELLS, np.int64))
    gx, gy, gz = (stack_array(AXIS_CELLS, np.float64), stack_array(AXIS_CELLS, np.float64),
                  stack_array(AXIS_CELLS, np.float64))
    r2, rp2, wf = search_r2(radius), rp * rp, float(w)
    mx = _axis_by_gap(fx - cx, cx, nx, cell, rp2, jx, gx)
    my = _axis_by_gap(fy - cy, cy, ny, cell, rp2, jy, gy)
    mz = _axis_by_gap(fz - cz, cz, nz, cell, rp2, jz, gz)
    seen, m = stack_array(SEEN, np.float32), 0
    best, best_d2, best_key = np.inf, np.float32(np.inf), np.int64(-1)
    for a in range(mx):
        ax = gx[U(a)]
        if ax * wf > best:
            break
        for b in range(my):
            axy = ax + gy[U(b)]
            if axy > rp2 or axy * wf > best:
                break
            base = (jx[U(a)] * ny + jy[U(b)]) * nz
            for e in range(mz):
                g2 = axy + gz[U(e)]
                if g2 > rp2 or g2 * wf > best:
                    break
                c = U(base + jz[U(e)])
                best, best_d2, best_key, m = _best_in(flat, map_hsv, order, starts[c], starts[c + U(1)], qxf,
                                                      qyf, qzf, r2, h, s, v, w, inv2c2, best, best_d2, best_key,
                                                      seen, m)
    if m <= k:
        return best  # fewer points read than k: whatever c* is, it ranks among the k nearest
    if best == np.inf:
        return best
    # Does c* rank among the k nearest? Every point nearer than c* lies in a cell read above (its gap
    # costs less than c*), so when all of them fit in ``seen`` and no other point ties c*'s distance,
    # counting there is exact.
    if m <= SEEN:
        ahead, ties = 0, 0
        for j in range(m):
            ahead += seen[U(j)] < best_d2
            ties += seen[U(j)] == best_d2
        if ties == 1:
            if ahead >= k:
                n = find_one(arrays, qx, qy, qz, radius, k, out_idx, out_d2)
                return best_of(map_hsv, out_idx, out_d2, n, h, s, v, w, inv2c2)
            return best
    # otherwise count again, ties by map index
    ahead = 0
    for a in range(mx):
        ax = gx[U(a)]
        if ax > best_d2:
            break
        for b in range(my):
            axy = ax + gy[U(b)]
            if axy > best_d2:
                break
            base = (jx[U(a)] * ny + jy[U(b)]) * nz
            for e in range(mz):
                if axy + gz[U(e)] > best_d2:
                    break
                c = U(base + jz[U(e)])
                ahead += _count_before(flat, order, starts[c], starts[c + U(1)], qxf, qyf, qzf, best_d2, best_key)
    if ahead >= k:
        n = find_one(arrays, qx, qy, qz, radius, k, out_idx, out_d2)
        return best_of(map_hsv, out_idx, out_d2, n, h, s, v, w, inv2c2)
    return best


@nb.njit(nogil=True, cache=True)
def build_hash(keys, run_start, run_end, cap):  # type: ignore[no-untyped-def]
    """Open-addressing table (cap a power of two) of the occupied cells' [start, end) runs."""
    hkeys = np.full(cap, -1, np.int64)
    hruns = np.zeros((cap, 2), np.int32)
    mask = cap - 1
    for j in range(keys.shape[0]):
        s = _hash_slot(keys[j], mask)
        while hkeys[s] >= 0:
            s = (s + 1) & mask
        hkeys[s] = keys[j]
        hruns[s, 0] = run_start[j]
        hruns[s, 1] = run_end[j]
    return hkeys, hruns


@nb.njit(nogil=True, cache=True)
def near_bits(occupied, dims, cell, radius):  # type: ignore[no-untyped-def]
    """Packed bit per cell of ``dims`` (edge ``cell``): some occupied cell lies within ``radius``.

    Box-to-box distance between cells is conservative (every point of a cell is in its box), so a
    cleared bit proves that no map point is within ``radius`` of any point of that cell.
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    bits = np.zeros((nx * ny * nz + 7) // 8, np.uint8)
    span = int(np.ceil(radius / cell)) + 1
    r2 = radius * radius
    for key in occupied:
        ix, rest = divmod(key, ny * nz)
        iy, iz = divmod(rest, nz)
        for dx in range(-span, span + 1):
            jx = ix + dx
            gx = max(abs(dx) - 1, 0) * cell
            if jx < 0 or jx >= nx or gx * gx >= r2:
                continue
            for dy in range(-span, span + 1):
                jy = iy + dy
                gy = max(abs(dy) - 1, 0) * cell
                if jy < 0 or jy >= ny or gx * gx + gy * gy >= r2:
                    continue
                for dz in range(-span, span + 1):
                    jz = iz + dz
                    gz = max(abs(dz) - 1, 0) * cell
                    if jz < 0 or jz >= nz or gx * gx + gy * gy + gz * gz >= r2:
                        continue
                    c = (jx * ny + jy) * nz + jz
                    bits[c >> 3] |= np.uint8(1 << (c & 7))
    return bits
