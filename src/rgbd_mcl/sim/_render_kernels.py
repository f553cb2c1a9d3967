"""Numba ray casting of the scene (private: rgbd_mcl.sim.camera validates inputs).

Rays are cast per pixel from the camera centre along ``R_world_camera @ ((u - cx)/fx, (v - cy)/fy, 1)``,
so the ray parameter at a hit is the optical-frame depth z. Primitives are found through a uniform 2D
grid over their footprints, walked in ray order (Amanatides and Woo); the walk stops once the nearest hit
so far is closer than the next cell. The floor z = 0 is an analytic plane.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

NO_HIT = -1

# view-independent shading per face orientation, so the map's colour matches every later view
_SHADE_X = 0.86
_SHADE_Y = 0.93
_SHADE_TOP = 1.0


@njit(nogil=True, cache=True)
def _hash01(ix: int, iy: int, seed: int) -> float:
    h = (ix * 374761393 + iy * 668265263 + seed * 1442695041) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    h = h ^ (h >> 16)
    return h / 4294967296.0


@njit(nogil=True, cache=True)
def _value_noise(s: float, t: float, seed: int) -> float:
    """Smooth noise in [0, 1]: bilinear blend of lattice hashes with a smoothstep."""
    fs, ft = math.floor(s), math.floor(t)
    i, j = int(fs), int(ft)
    a, b = s - fs, t - ft
    a = a * a * (3.0 - 2.0 * a)
    b = b * b * (3.0 - 2.0 * b)
    v00, v10 = _hash01(i, j, seed), _hash01(i + 1, j, seed)
    v01, v11 = _hash01(i, j + 1, seed), _hash01(i + 1, j + 1, seed)
    return (v00 * (1 - a) + v10 * a) * (1 - b) + (v01 * (1 - a) + v11 * a) * b


@njit(nogil=True, cache=True)
def _mix_weight(pattern: int, period: float, seed: int, s: float, t: float) -> float:
    """Weight of colour b at texture coordinates (s, t), metres (see rgbd_mcl.sim.scene.Pattern)."""
    if pattern == 1:
        return float(math.floor(s / period) & 1)
    if pattern == 2:
        return float(math.floor(t / period) & 1)
    if pattern == 3:
        return float((math.floor(s / period) + math.floor(t / period)) & 1)
    if pattern == 4:
        w = 0.7 * _value_noise(s / period, t / period, seed)
        w += 0.3 * _value_noise(2.3 * s / period, 2.3 * t / period, seed + 7)
        return w
    return 0.0


@njit(nogil=True, cache=True)
def _box_hit(
    ox: float,
    oy: float,
    oz: float,
    dx: float,
    dy: float,
    dz: float,
    lo: np.ndarray,
    hi: np.ndarray,
    best: float,
) -> tuple[float, int, float]:
    """Entry depth (or inf), the entered face's axis and its sign, for one box."""
    t0, t1 = 1e-6, best
    axis, sign = -1, 0.0
    o = (ox, oy, oz)
    d = (dx, dy, dz)
    for k in range(3):
        if abs(d[k]) < 1e-12:
            if o[k] < lo[k] or o[k] > hi[k]:
                return math.inf, -1, 0.0
            continue
        inv = 1.0 / d[k]
        ta, tb = (lo[k] - o[k]) * inv, (hi[k] - o[k]) * inv
        sg = -1.0
        if ta > tb:
            ta, tb = tb, ta
            sg = 1.0
        if ta > t0:
            t0, axis, sign = ta, k, sg
        t1 = min(t1, tb)
        if t0 > t1:
            return math.inf, -1, 0.0
    if axis < 0:  # origin inside the box: not a surface this camera can see
        return math.inf, -1, 0.0
    return t0, axis, sign


@njit(nogil=True, cache=True)
def _cyl_hit(
    ox: float, oy: float, oz: float, dx: float, dy: float, dz: float, c: np.ndarray, best: float
) -> tuple[float, bool]:
    """Depth (or inf) of a vertical cylinder's side or top, and whether the top was hit."""
    px, py = ox - c[0], oy - c[1]
    a = dx * dx + dy * dy
    cc = px * px + py * py - c[2] * c[2]
    if cc < 0.0:
        return math.inf, False
    if a > 1e-18:
        b = px * dx + py * dy
        disc = b * b - a * cc
        if disc >= 0.0:
            t = (-b - math.sqrt(disc)) / a
            if 1e-6 < t < best:
                z = oz + t * dz
                if c[3] <= z <= c[4]:
                    return t, False
    if dz < 0.0 and oz > c[4]:
        t = (c[4] - oz) / dz
        if 1e-6 < t < best:
            qx, qy = px + t * dx, py + t * dy
            if qx * qx + qy * qy <= c[2] * c[2]:
                return t, True
    return math.inf, False


@njit(nogil=True, cache=True)
def cast_pixels(
    u: np.ndarray,
    v: np.ndarray,
    fx: float,
    fy: float,
    cx: float,
    cy: float,
    R: np.ndarray,
    t_cam: np.ndarray,
    t_far: float,
    with_color: bool,
    box_lo: np.ndarray,
    box_hi: np.ndarray,
    box_mat: np.ndarray,
    cyl: np.ndarray,
    cyl_mat: np.ndarray,
    room_rect: np.ndarray,
    room_mat: np.ndarray,
    floor_mat: int,
    mat_a: np.ndarray,
    mat_b: np.ndarray,
    mat_pattern: np.ndarray,
    mat_period: np.ndarray,
    mat_seed: np.ndarray,
    grid_origin: np.ndarray,
    grid_cell: float,
    nx: int,
    ny: int,
    cell_start: np.ndarray,
    cell_items: np.ndarray,
    out_z: np.ndarray,
    out_cos: np.ndarray,
    out_rgb: np.ndarray,
    out_surface: np.ndarray,
) -> None:
    """Noise-free depth z (inf: nothing within t_far), |cos| of the incidence angle, linear RGB in [0, 1]
    and the surface hit (box index, nb + cylinder index, nb + nc for the floor, -1 none) per pixel."""
    nb = box_lo.shape[0]
    n_prim = nb + cyl.shape[0]
    ox, oy, oz = t_cam[0], t_cam[1], t_cam[2]
    gx0, gy0 = grid_origin[0], grid_origin[1]
    for i in range(u.shape[0]):
        xc, yc = (u[i] - cx) / fx, (v[i] - cy) / fy
        dx = R[0, 0] * xc + R[0, 1] * yc + R[0, 2]
        dy = R[1, 0] * xc + R[1, 1] * yc + R[1, 2]
        dz = R[2, 0] * xc + R[2, 1] * yc + R[2, 2]
        best, surf, axis, sign, top = t_far, NO_HIT, -1, 0.0, False
        if dz < 0.0:
            tf = -oz / dz
            if tf < best:
                best, surf = tf, n_prim
        # 2D grid walk over the ray's footprint
        ix = min(max(math.floor((ox - gx0) / grid_cell), 0), nx - 1)
        iy = min(max(math.floor((oy - gy0) / grid_cell), 0), ny - 1)
        step_x, step_y = (1 if dx > 0 else -1), (1 if dy > 0 else -1)
        if abs(dx) > 1e-12:
            tmx = (gx0 + (ix + (1 if dx > 0 else 0)) * grid_cell - ox) / dx
            tdx = grid_cell / abs(dx)
        else:
            tmx, tdx = math.inf, math.inf
        if abs(dy) > 1e-12:
            tmy = (gy0 + (iy + (1 if dy > 0 else 0)) * grid_cell - oy) / dy
            tdy = grid_cell / abs(dy)
        else:
            tmy, tdy = math.inf, math.inf
        while True:
            c = iy * nx + ix
            for k in range(cell_start[c], cell_start[c + 1]):
                p = cell_items[k]
                if p < nb:
                    t, ax, sg = _box_hit(ox, oy, oz, dx, dy, dz, box_lo[p], box_hi[p], best)
                    if t < best:
                        best, surf, axis, sign, top = t, p, ax, sg, False
                else:
                    t, tp = _cyl_hit(ox, oy, oz, dx, dy, dz, cyl[p - nb], best)
                    if t < best:
                        best, surf, axis, sign, top = t, p, -1, 0.0, tp
            t_exit = min(tmx, tmy)
            if best <= t_exit:
                break
            if tmx < tmy:
                ix += step_x
                tmx += tdx
            else:
                iy += step_y
                tmy += tdy
            if ix < 0 or iy < 0 or ix >= nx or iy >= ny:
                break
        out_surface[i] = surf
        if surf == NO_HIT:
            out_z[i] = math.inf
            out_cos[i] = 0.0
            if with_color:
                out_rgb[i, 0] = out_rgb[i, 1] = out_rgb[i, 2] = 0.5
            continue
        out_z[i] = best
        hx, hy, hz = ox + best * dx, oy + best * dy, oz + best * dz
        dn = math.sqrt(dx * dx + dy * dy + dz * dz)
        # surface normal, texture coordinates (s, t), shade and material
        if surf == n_prim:
            nxv, nyv, nzv = 0.0, 0.0, 1.0
            s, tt, shade = hx, hy, _SHADE_TOP
            mat = floor_mat
            for r in range(room_rect.shape[0]):
                if room_rect[r, 0] <= hx < room_rect[r, 2] and room_rect[r, 1] <= hy < room_rect[r, 3]:
                    mat = room_mat[r]
                    break
        elif surf < nb:
            mat = box_mat[surf]
            nxv, nyv, nzv = 0.0, 0.0, 0.0
            if axis == 0:
                nxv, s, tt, shade = sign, hy, hz, _SHADE_X
            elif axis == 1:
                nyv, s, tt, shade = sign, hx, hz, _SHADE_Y
            else:
                nzv, s, tt, shade = sign, hx, hy, _SHADE_TOP
        else:
            cc = cyl[surf - nb]
            mat = cyl_mat[surf - nb]
            if top:
                nxv, nyv, nzv = 0.0, 0.0, 1.0
                s, tt, shade = hx, hy, _SHADE_TOP
            else:
                rx, ry = (hx - cc[0]) / cc[2], (hy - cc[1]) / cc[2]
                nxv, nyv, nzv = rx, ry, 0.0
                s, tt = math.atan2(ry, rx) * cc[2], hz
                shade = 0.5 * (_SHADE_X + _SHADE_Y) + 0.04 * rx
        out_cos[i] = abs(dx * nxv + dy * nyv + dz * nzv) / dn
        if with_color:
            w = _mix_weight(mat_pattern[mat], mat_period[mat], mat_seed[mat], s, tt)
            for ch in range(3):
                out_rgb[i, ch] = shade * ((1.0 - w) * mat_a[mat, ch] + w * mat_b[mat, ch])
