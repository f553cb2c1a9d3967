"""The fused likelihood kernel: transform, neighbour search and scoring in one compiled loop.

A point's score is exp(-min match cost) over its k nearest map points (``best_match``): the best
neighbour's exp(-cost), as exp is monotone. ``best_match`` is resolved at compile time from the type of
the index's kernel arrays (one NamedTuple class per index), so one cached kernel serves every index; a
search function passed as an argument would instead be recompiled in every process.

The two steps around it are chosen the same way, by ``particle_poses`` and ``score_points``: for a
``ScoredField`` (the approximate field index with its score table) they are ``_field_scoring``'s
float32 loop; for every other index the float64 camera poses and point_term(exp(-best_match)).
"""

from __future__ import annotations

from typing import Any, cast

import numba as nb
import numpy as np
from numba.extending import overload

from rgbd_mcl.map.kernels import best_match
from rgbd_mcl.mcl._field_scoring import ScoredField, field_poses, field_score_points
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
    """The camera poses of particles [start, start + n) in the form ``score_points`` takes for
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


def score_points(
    arrays: Any, poses: Any, pts: Any, hsv: Any, inv2s2: Any, radius: float, k: int, inv2c2: float,
    outlier: float, use_sum: bool, idx: Any, d2: Any, out: Any, start: int, n: int,
) -> None:
    """Add every observed point's term (camera frame ``pts`` (m, 3), colours ``hsv``, distance weights
    ``inv2s2``) to out[start + i] for the n particles of ``poses``, each particle's points in order;
    compiled code only. The loops live here so that they run without NRT; ``idx`` and ``d2`` are the
    neighbour search's scratch."""
    raise NotImplementedError("score_points is compiled into kernels; call it from an njit function")


@overload(score_points, jit_options=_LOOP_JIT)
def _score_points_typed(arrays, poses, pts, hsv, inv2s2, radius, k, inv2c2, outlier, use_sum, idx, d2, out, start, n):  # type: ignore[no-untyped-def]
    if _is_field(arrays):
        def field_impl(arrays, poses, pts, hsv, inv2s2, radius, k, inv2c2, outlier, use_sum, idx, d2, out, start, n):  # type: ignore[no-untyped-def]
            field_score_points(arrays, poses, pts, hsv, inv2s2, radius, inv2c2, out, start, n)
        return field_impl

    def impl(arrays, poses, pts, hsv, inv2s2, radius, k, inv2c2, outlier, use_sum, idx, d2, out, start, n):  # type: ignore[no-untyped-def]
        Rs, ts = poses
        # point-major: the particles' nearby queries reuse the map cells the point's first query read
        for j in range(pts.shape[0]):
            x, y, z, h, s, v, w = pts[j, 0], pts[j, 1], pts[j, 2], hsv[j, 0], hsv[j, 1], hsv[j, 2], inv2s2[j]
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

    Point-major: one observed point is scored for every particle (of a block, for the field) before the
    next, so the particles' nearby queries reuse the map cells just read.
    """
    n = max(end - start, 0)
    poses = particle_poses(arrays, states, T_bc, start, n)
    for i in range(n):
        out[start + i] = 0.0
    idx, d2 = np.empty(k, np.int64), np.empty(k, np.float32)
    score_points(arrays, poses, pts, hsv, inv2s2, radius, k, inv2c2, outlier, use_sum, idx, d2, out, start, n)
    for i in range(n):
        out[start + i] = finish(out[start + i], pts.shape[0], use_sum)
