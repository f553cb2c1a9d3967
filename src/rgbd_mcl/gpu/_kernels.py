# mypy: ignore-errors
# (CUDA kernels: typed by numba at compile time; rgbd_mcl.gpu.correction is the typed API)
"""CUDA kernels of the correction: the same likelihood as ``mcl._likelihood_kernels.log_likelihood``.

Imported only once the ``cuda`` strategy is chosen (it imports ``numba.cuda``). The arithmetic follows
the CPU kernels operation by operation, with the same float32/float64 widths, so that each
(particle, point) pair's best match cost is the CPU's bit for bit:

- NVVM contracts a multiply feeding an add into one FMA by default, which rounds once where the CPU
  (no fastmath) rounds twice; every such pair goes through ``fmul``/``fadd``/``dmul``/``dadd``, the
  ``__f*_rn`` intrinsics that CUDA never contracts (plain operators on numba's simulator, which runs
  Python and has no libdevice).
- The simulator runs the kernels as Python on numpy scalars, where ``1.0 - float32`` stays float32
  (NumPy 2 promotion) while numba widens it; widenings are therefore written out with ``float()``.
- exp and log come from libdevice on a GPU, from libm on the CPU: they may differ by an ulp, so the
  log-likelihoods agree to ~1e-15 relative, not bit for bit.

Particle poses arrive composed on the CPU (``_cpu_kernels.camera_poses``: libdevice's sin and cos are
not libm's). Map arrays travel in one layout for every index: ``xyz``/``hsv`` flat (3n,) float32, ``order`` int64,
``fp`` float64 and ``ip`` int64 parameters, two int32 tables, ``near`` uint8 and ``hkeys`` int64 (the
grid's; one-element placeholders for the lookup). See ``correction.DeviceMap``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import config, cuda

from rgbd_mcl.map.kernels import NEAR_SPLIT, PAD

#: Largest k: the sensor model's bound (SensorModel.k <= 64); the top-k list lives in local memory.
K_MAX = 64
#: Threads per block of every kernel.
BLOCK = 128
_HASH_MUL = np.uint64(0x9E3779B97F4A7C15)  # the grid's Fibonacci hash (map/_grid_kernels.py)
_HASH_SHIFT = np.uint64(20)

if config.ENABLE_CUDASIM:
    # the simulator has no libdevice (its stubs return None); Python's operators round each step

    @cuda.jit(device=True)
    def fmul(a, b):
        return a * b

    @cuda.jit(device=True)
    def fadd(a, b):
        return a + b

    dmul, dadd = fmul, fadd
else:  # pragma: no cover - needs a GPU
    from numba.cuda import libdevice

    fmul, fadd, dmul, dadd = libdevice.fmul_rn, libdevice.fadd_rn, libdevice.dmul_rn, libdevice.dadd_rn


@cuda.jit(device=True)
def sq_dist(xyz, i, qx, qy, qz):
    """float32 squared distance from internal map point i, summed in the CPU's order."""
    dx = xyz[3 * i] - qx
    dy = xyz[3 * i + 1] - qy
    dz = xyz[3 * i + 2] - qz
    return fadd(fadd(fmul(dx, dx), fmul(dy, dy)), fmul(dz, dz))


@cuda.jit(device=True)
def match_cost(hsv, i, h, s, v, d2, w, inv2c2):
    """``map._search_kernels.match_cost``: d2 w + c^2 inv2c2 with the hue-aware colour distance c."""
    e = float(fmul(d2, w))
    if inv2c2 > 0.0:
        mh, ms, mv = hsv[3 * i], hsv[3 * i + 1], hsv[3 * i + 2]
        dh = float(abs(h - mh))
        dh = 2.0 * min(dh, 1.0 - dh) * float(min(s, ms))
        ds = s - ms
        dv = v - mv
        e = dadd(e, dmul(dadd(dadd(dmul(dh, dh), float(fmul(ds, ds))), float(fmul(dv, dv))), inv2c2))
    return e


@cuda.jit(device=True)
def axis_cells(q, r, o, inv, ncell):
    """The grid's ``_axis_cells``: cells [c0, c1] touched by [q - r, q + r]; c0 > c1 when none."""
    f0 = (q - r - o) * inv
    f1 = (q + r - o) * inv
    if not (f1 >= 0.0 and f0 < ncell):
        return 1, 0
    # int(): CUDA types math.floor as a float (the simulator and the CPU as an int)
    return int(math.floor(max(f0, 0.0))), int(math.floor(min(f1, ncell - 1.0)))  # noqa: RUF046


@cuda.jit(device=True)
def gap(q, lo, hi):
    if q < lo:
        return lo - q
    if q > hi:
        return q - hi
    return 0.0


@cuda.jit(device=True)
def far(near, ox, oy, oz, cell, nx, ny, nz, x, y, z):
    """The grid's ``_far``: no map point within the build radius of the query's half-cell."""
    inv = NEAR_SPLIT / cell
    cx, cy, cz = (x - ox) * inv, (y - oy) * inv, (z - oz) * inv
    fx, fy, fz = NEAR_SPLIT * nx, NEAR_SPLIT * ny, NEAR_SPLIT * nz
    if not (cx >= 0.0 and cy >= 0.0 and cz >= 0.0 and cx < fx and cy < fy and cz < fz):
        return False
    c = (int(cx) * fy + int(cy)) * fz + int(cz)
    return ((near[c >> 3] >> (c & 7)) & 1) == 0


@cuda.jit(device=True)
def hash_run(hkeys, hruns, key):
    """The grid's ``_hash_run``: [start, end) of the occupied cell ``key``, (0, 0) when empty."""
    mask = hkeys.shape[0] - 1
    s = np.int64((np.uint64(key) * _HASH_MUL) >> _HASH_SHIFT) & mask
    while True:
        h = hkeys[s]
        if h == key:
            return hruns[2 * s], hruns[2 * s + 1]
        if h < 0:
            return 0, 0
        s = (s + 1) & mask


@cuda.jit(device=True)
def offer(xyz, order, s, e, qx, qy, qz, r2, k, kd2, kkey, kidx, n):
    """Fold the run [s, e) into the sorted top-k (d2, map index) list of the points within R."""
    for i in range(s, e):
        d2 = sq_dist(xyz, i, qx, qy, qz)
        if not d2 < r2:
            continue
        key = order[i]
        if n == k and not (d2 < kd2[k - 1] or (d2 == kd2[k - 1] and key < kkey[k - 1])):
            continue
        j = n if n < k else k - 1
        while j > 0 and (kd2[j - 1] > d2 or (kd2[j - 1] == d2 and kkey[j - 1] > key)):
            kd2[j], kkey[j], kidx[j] = kd2[j - 1], kkey[j - 1], kidx[j - 1]
            j -= 1
        kd2[j], kkey[j], kidx[j] = d2, key, i
        if n < k:
            n += 1
    return n


@cuda.jit(device=True)
def grid_cost(xyz, hsv, order, fp, ip, starts, hruns, near, hkeys, qx, qy, qz, radius, k, h, s, v, w, inv2c2):
    """Exact ``best_match`` on a grid: min match cost over the k nearest map points within ``radius``
    (nearest by (float32 d2, map index)), inf when there are none.

    Reads every cell of ``find_one``'s range (the query's box padded by PAD) from the sorted runs and
    keeps the top k in local memory; no pruning by cost, so no second pass is needed.
    """
    ox, oy, oz, cell, build_radius = fp[0], fp[1], fp[2], fp[3], fp[4]
    nx, ny, nz, dense = ip[0], ip[1], ip[2], ip[3]
    qxf, qyf, qzf = np.float32(qx), np.float32(qy), np.float32(qz)
    x, y, z = float(qxf), float(qyf), float(qzf)
    rp = radius * (1.0 + PAD)
    inv = 1.0 / cell
    x0, x1 = axis_cells(x, rp, ox, inv, nx)
    y0, y1 = axis_cells(y, rp, oy, inv, ny)
    z0, z1 = axis_cells(z, rp, oz, inv, nz)
    if x0 > x1 or y0 > y1 or z0 > z1:
        return math.inf
    if dense != 0 and radius <= build_radius and far(near, ox, oy, oz, cell, nx, ny, nz, x, y, z):
        return math.inf
    rf = np.float32(radius)
    r2 = fmul(rf, rf)
    kd2 = cuda.local.array(K_MAX, np.float32)
    kkey = cuda.local.array(K_MAX, np.int64)
    kidx = cuda.local.array(K_MAX, np.int64)
    n = 0
    for ix in range(x0, x1 + 1):
        lo = ox + ix * cell
        gx = gap(x, lo, lo + cell)
        for iy in range(y0, y1 + 1):
            lo = oy + iy * cell
            gy = gap(y, lo, lo + cell)
            if gx * gx + gy * gy > rp * rp:
                continue  # the column lies outside the padded sphere
            base = (ix * ny + iy) * nz
            if dense != 0:
                n = offer(xyz, order, starts[base + z0], starts[base + z1 + 1], qxf, qyf, qzf, r2, k, kd2,
                          kkey, kidx, n)
            else:
                for iz in range(z0, z1 + 1):
                    rs, re = hash_run(hkeys, hruns, base + iz)
                    n = offer(xyz, order, rs, re, qxf, qyf, qzf, r2, k, kd2, kkey, kidx, n)
    best = math.inf
    for j in range(n):
        best = min(best, match_cost(hsv, kidx[j], h, s, v, kd2[j], w, inv2c2))
    return best


@cuda.jit(device=True)
def lookup_cost(xyz, hsv, order, fp, ip, coarse, fine, near, hkeys, qx, qy, qz, radius, k, h, s, v, w,
                inv2c2):
    """The lookup field's one candidate (``_lookup_kernels.find_one``) and its match cost, inf when the
    voxel holds none within ``radius``."""
    ox, oy, oz, inv = fp[0], fp[1], fp[2], fp[3]
    cx, cy, cz = ip[0], ip[1], ip[2]
    if k < 1:
        return math.inf
    qxf, qyf, qzf = np.float32(qx), np.float32(qy), np.float32(qz)
    fx = (float(qxf) - ox) * inv
    fy = (float(qyf) - oy) * inv
    fz = (float(qzf) - oz) * inv
    if not (fx >= 0.0 and fy >= 0.0 and fz >= 0.0 and fx < 4.0 * cx and fy < 4.0 * cy and fz < 4.0 * cz):
        return math.inf
    ix, iy, iz = int(fx), int(fy), int(fz)
    b = coarse[((ix >> 2) * cy + (iy >> 2)) * cz + (iz >> 2)]
    if b < 0:
        return math.inf
    p = fine[(b << 6) | ((ix & 3) << 4) | ((iy & 3) << 2) | (iz & 3)]
    if p < 0:
        return math.inf
    d2 = sq_dist(xyz, p, qxf, qyf, qzf)
    rf = np.float32(radius)
    if not d2 < fmul(rf, rf):
        return math.inf
    return match_cost(hsv, p, h, s, v, d2, w, inv2c2)


@cuda.jit(device=True)
def query(poses, i, pts, j):
    """Point j of the camera frame moved to the map by particle i's T_world_camera (poses (12, n): R
    row-major, then t), summed as the CPU kernel sums it."""
    x, y, z = float(pts[j, 0]), float(pts[j, 1]), float(pts[j, 2])
    qx = dadd(dadd(dadd(dmul(poses[0, i], x), dmul(poses[1, i], y)), dmul(poses[2, i], z)), poses[9, i])
    qy = dadd(dadd(dadd(dmul(poses[3, i], x), dmul(poses[4, i], y)), dmul(poses[5, i], z)), poses[10, i])
    qz = dadd(dadd(dadd(dmul(poses[6, i], x), dmul(poses[7, i], y)), dmul(poses[8, i], z)), poses[11, i])
    return qx, qy, qz


@cuda.jit(device=True)
def point_term(best, outlier, use_sum):
    p = dadd(outlier, dmul(1.0 - outlier, math.exp(-best)))
    return p if use_sum else math.log(p)


def make_kernels(cost):
    """The three kernels over one index's ``cost`` device function: (terms, finish, costs).

    ``terms``: thread t scores particle t % n over the points of lane t // n (a contiguous slice, in
    order) into ``partial[lane, particle]``; consecutive threads take consecutive particles and the
    same point, so in tracking a warp reads the same few cells. ``finish`` sums the lanes in order: a
    fixed order for given (n, m), so results never vary from run to run. ``costs`` writes each pair's
    best match cost (n, m), for equality checks.
    """

    @cuda.jit
    def terms(xyz, hsv, order, fp, ip, ta, tb, near, hkeys, poses, pts, obs_hsv, inv2s2, radius, k, inv2c2,
              outlier, use_sum, n, lanes, partial):
        t = cuda.grid(1)
        if t >= n * lanes:
            return
        i = t % n
        lane = t // n
        m = pts.shape[0]
        acc = 0.0
        for j in range(lane * m // lanes, (lane + 1) * m // lanes):
            qx, qy, qz = query(poses, i, pts, j)
            c = cost(xyz, hsv, order, fp, ip, ta, tb, near, hkeys, qx, qy, qz, radius, k, obs_hsv[j, 0],
                     obs_hsv[j, 1], obs_hsv[j, 2], inv2s2[j], inv2c2)
            acc += point_term(c, outlier, use_sum)
        partial[lane, i] = acc

    @cuda.jit
    def finish(partial, m, use_sum, out):
        i = cuda.grid(1)
        if i >= out.shape[0]:
            return
        acc = 0.0
        for lane in range(partial.shape[0]):
            acc += partial[lane, i]
        if m == 0:
            out[i] = 0.0
        elif use_sum:
            out[i] = math.log(acc / m)
        else:
            out[i] = acc

    @cuda.jit
    def costs(xyz, hsv, order, fp, ip, ta, tb, near, hkeys, poses, pts, obs_hsv, inv2s2, radius, k, inv2c2,
              out):
        t = cuda.grid(1)
        n, m = out.shape[0], out.shape[1]
        if t >= n * m:
            return
        i = t % n
        j = t // n
        qx, qy, qz = query(poses, i, pts, j)
        out[i, j] = cost(xyz, hsv, order, fp, ip, ta, tb, near, hkeys, qx, qy, qz, radius, k, obs_hsv[j, 0],
                         obs_hsv[j, 1], obs_hsv[j, 2], inv2s2[j], inv2c2)

    return terms, finish, costs


KERNELS = {"grid": make_kernels(grid_cost), "lookup": make_kernels(lookup_cost)}
