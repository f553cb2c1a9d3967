"""The fused likelihood kernel: transform, neighbour search and scoring in one compiled loop.

A point's score is exp(-min match cost) over its k nearest map points (``best_match``): the best
neighbour's exp(-cost), as exp is monotone. ``best_match`` is resolved at compile time from the type of
the index's kernel arrays (one NamedTuple class per index), so one cached kernel serves every index; a
search function passed as an argument would instead be recompiled in every process.

The two steps around it are chosen the same way, by ``particle_poses`` and ``score_point``: for a
``ScoredField`` (the approximate field index with its score table) they are ``_field_scoring``'s
float32 loop; for every other index the float64 camera poses and point_term(exp(-best_match)).
"""

from __future__ import annotations

from typing import Any, cast

import numba as nb
import numpy as np
from numba.extending import overload

from rgbd_mcl.map.kernels import best_match
from rgbd_mcl.mcl._field_scoring import ScoredField, field_poses, field_score_point
from rgbd_mcl.mcl._kernels import camera_pose

#: The particle loop runs without NRT: arrays taken out of the index's tuple then cost nothing.
_LOOP_JIT = cast(Any, {"nogil": True, "_nrt": False})


@nb.njit(inline="always", nogil=True, cache=True)
def finish(acc: float, m: int, use_sum: bool) -> float:
    if m == 0:
        return 0.0
    return np.log(acc / m) if use_sum else acc


@nb.njit(inline="always", nogil=True, cache=True)
def point_term(best: float, outlier: float, use_sum: bool) -> float:
    p = outlier + (1.0 - outlier) * best
    return p if use_sum else np.log(p)


def _is_field(arrays: Any) -> bool:
    return getattr(arrays, "instance_class", None) is ScoredField


def particle_poses(arrays: Any, states: Any, T_bc: Any, start: int, n: int) -> Any:
    """The camera poses of particles [start, start + n) in the form ``score_point`` takes for
    ``arrays``; compiled code only."""
    raise NotImplementedError("particle_poses is compiled into kernels; call it from an njit function")


@overload(particle_poses)
def _particle_poses_typed(arrays, states, T_bc, start, n):  # type: ignore[no-untyped-def]
    if _is_field(arrays):
        return field_poses.py_func

    def impl(arrays, states, T_bc, start, n):  # type: ignore[no-untyped-def]
        Rs, ts = np.empty((n, 3, 3)), np.empty((n, 3))
        Rb, tb = np.empty((3, 3)), np.empty(3)
        for i in range(n):
            camera_pose(states, start + i, T_bc, Rs[i], ts[i], Rb, tb)
        return Rs, ts
    return impl


def score_point(
    arrays: Any, poses: Any, x: float, y: float, z: float, h: float, s: float, v: float, w: float,
    radius: float, k: int, inv2c2: float, outlier: float, use_sum: bool, idx: Any, d2: Any, out: Any,
    start: int, n: int,
) -> None:
    """Add one observed point's term (camera frame x, y, z; colour h, s, v; distance weight w) to
    out[start + i] for the n particles of ``poses``; compiled code only. The particle loop lives here so
    that it runs without NRT; ``idx`` and ``d2`` are the neighbour search's scratch."""
    raise NotImplementedError("score_point is compiled into kernels; call it from an njit function")


@overload(score_point, jit_options=_LOOP_JIT)
def _score_point_typed(arrays, poses, x, y, z, h, s, v, w, radius, k, inv2c2, outlier, use_sum, idx, d2,  # type: ignore[no-untyped-def]
                       out, start, n):
    if _is_field(arrays):
        def field_impl(arrays, poses, x, y, z, h, s, v, w, radius, k, inv2c2, outlier, use_sum, idx, d2,  # type: ignore[no-untyped-def]
                       out, start, n):
            field_score_point(arrays, poses, x, y, z, h, s, v, w, radius, inv2c2, out, start, n)
        return field_impl

    def impl(arrays, poses, x, y, z, h, s, v, w, radius, k, inv2c2, outlier, use_sum, idx, d2, out, start, n):  # type: ignore[no-untyped-def]
        Rs, ts = poses
        for i in range(n):
            R, t = Rs[i], ts[i]
            cost = best_match(arrays, R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0],
                              R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1],
                              R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2], radius, k, h, s, v, w, inv2c2,
                              idx, d2)
            out[start + i] += point_term(np.exp(-cost), outlier, use_sum)
    return impl


@nb.njit(nogil=True, cache=True)
def log_likelihood(  # type: ignore[no-untyped-def]
    arrays, states, T_bc, pts, hsv, inv2s2, radius, k, inv2c2, outlier, use_sum, out, start, end
):
    """out[i] for particles [start, end): log-likelihood of the points ``pts`` (m, 3, camera frame).

    Point-major: one observed point is scored for every particle before the next, so the particles'
    nearby queries reuse the map cells just read (each particle still sums its points in order).
    """
    n = max(end - start, 0)
    poses = particle_poses(arrays, states, T_bc, start, n)
    idx, d2 = np.empty(k, np.int64), np.empty(k, np.float32)
    for i in range(n):
        out[start + i] = 0.0
    for j in range(pts.shape[0]):
        score_point(arrays, poses, pts[j, 0], pts[j, 1], pts[j, 2], hsv[j, 0], hsv[j, 1], hsv[j, 2], inv2s2[j],
                    radius, k, inv2c2, outlier, use_sum, idx, d2, out, start, n)
    for i in range(n):
        out[start + i] = finish(out[start + i], pts.shape[0], use_sum)
