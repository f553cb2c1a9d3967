"""The fused likelihood kernel: transform, neighbour search and scoring in one compiled loop.

``find_one`` is resolved at compile time from the type of the index's kernel arrays (one NamedTuple
class per index), so one cached kernel serves every index; a search function passed as an argument
would instead be recompiled in every process.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from rgbd_mcl._kernels import camera_pose
from rgbd_mcl.map._find import find_one


@nb.njit(inline="always", nogil=True, cache=True)
def best_score(
    map_hsv: np.ndarray, hsv: np.ndarray, j: int, idx: np.ndarray, d2: np.ndarray, n: int, inv2s2: float,
    inv2c2: float,
) -> float:
    """max over the n neighbours of exp(-d^2 inv2s2 - c^2 inv2c2) for observed point j."""
    h, s, v = hsv[j, 0], hsv[j, 1], hsv[j, 2]
    best = 0.0
    for m in range(n):
        e = d2[m] * inv2s2
        if inv2c2 > 0.0:
            q = idx[m]
            dh = abs(h - map_hsv[q, 0]) % 1.0
            dh = 2.0 * min(dh, 1.0 - dh) * min(s, map_hsv[q, 1])
            ds = s - map_hsv[q, 1]
            dv = v - map_hsv[q, 2]
            e += (dh * dh + ds * ds + dv * dv) * inv2c2
        best = max(best, np.exp(-e))
    return best


@nb.njit(inline="always", nogil=True, cache=True)
def finish(acc: float, m: int, use_sum: bool) -> float:
    if m == 0:
        return 0.0
    return np.log(acc / m) if use_sum else acc


@nb.njit(inline="always", nogil=True, cache=True)
def point_term(best: float, outlier: float, use_sum: bool) -> float:
    p = outlier + (1.0 - outlier) * best
    return p if use_sum else np.log(p)


@nb.njit(nogil=True, cache=True)
def log_likelihood(
    arrays, states, T_bc, pts, hsv, inv2s2, radius, k, inv2c2, outlier, use_sum, out, start, end
):  # type: ignore[no-untyped-def]
    """out[i] for particles [start, end): log-likelihood of the points ``pts`` (m, 3, camera frame)."""
    R, t, Rb, tb = np.empty((3, 3)), np.empty(3), np.empty((3, 3)), np.empty(3)
    idx, d2 = np.empty(k, np.int64), np.empty(k, np.float32)
    map_hsv = arrays.hsv
    for i in range(start, end):
        camera_pose(states, i, T_bc, R, t, Rb, tb)
        acc = 0.0
        for j in range(pts.shape[0]):
            x, y, z = pts[j, 0], pts[j, 1], pts[j, 2]
            n = find_one(arrays, R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0],
                         R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1],
                         R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2], radius, k, idx, d2)
            acc += point_term(best_score(map_hsv, hsv, j, idx, d2, n, inv2s2[j], inv2c2), outlier, use_sum)
        out[i] = finish(acc, pts.shape[0], use_sum)
