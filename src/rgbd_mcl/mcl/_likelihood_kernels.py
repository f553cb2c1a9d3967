"""The fused likelihood kernel: transform, neighbour search and scoring in one compiled loop.

A point's score is exp(-min match cost) over its k nearest map points (``best_match``): the best
neighbour's exp(-cost), as exp is monotone. ``best_match`` is resolved at compile time from the type of
the index's kernel arrays (one NamedTuple class per index), so one cached kernel serves every index; a
search function passed as an argument would instead be recompiled in every process.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from rgbd_mcl.map._find import best_match
from rgbd_mcl.mcl._kernels import camera_pose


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
def log_likelihood(  # type: ignore[no-untyped-def]
    arrays, states, T_bc, pts, hsv, inv2s2, radius, k, inv2c2, outlier, use_sum, out, start, end
):
    """out[i] for particles [start, end): log-likelihood of the points ``pts`` (m, 3, camera frame).

    Point-major: one observed point is scored for every particle before the next, so the particles'
    nearby queries reuse the map cells just read (each particle still sums its points in order).
    """
    n = end - start
    Rs, ts = np.empty((max(n, 0), 3, 3)), np.empty((max(n, 0), 3))
    Rb, tb = np.empty((3, 3)), np.empty(3)
    idx, d2 = np.empty(k, np.int64), np.empty(k, np.float32)
    for i in range(n):
        camera_pose(states, start + i, T_bc, Rs[i], ts[i], Rb, tb)
        out[start + i] = 0.0
    for j in range(pts.shape[0]):
        x, y, z = pts[j, 0], pts[j, 1], pts[j, 2]
        h, s, v, w = hsv[j, 0], hsv[j, 1], hsv[j, 2], inv2s2[j]
        for i in range(n):
            R, t = Rs[i], ts[i]
            cost = best_match(arrays, R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0],
                              R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1],
                              R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2], radius, k, h, s, v, w, inv2c2,
                              idx, d2)
            out[start + i] += point_term(np.exp(-cost), outlier, use_sum)
    for i in range(n):
        out[start + i] = finish(out[start + i], pts.shape[0], use_sum)
