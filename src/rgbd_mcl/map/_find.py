"""``find_one`` and ``best_match`` for any index, chosen at compile time by the NamedTuple class of its
kernel arrays.

Every index's ``kernel_arrays()`` is an instance of its own NamedTuple class (``GridArrays``,
``OctreeArrays``, ``LookupArrays``, ``FieldArrays``); numba types each as a distinct NamedTuple, so a
kernel that calls ``find_one(arrays, ...)`` compiles (and caches) one specialisation per index with no runtime dispatch
and no function passed as an argument (which would defeat ``cache=True``). The kernels and the loops
here run without NRT (see ``KERNEL_JIT``); each kernel-arrays tuple carries a ``stamp`` of the kernel
sources so that cached callers recompile when a kernel changes (see ``source_stamp``).
"""

from __future__ import annotations

from typing import Any, cast

import numba as nb
import numpy as np
from numba.extending import overload

from rgbd_mcl.map import _field_kernels, _grid_kernels, _lookup_kernels, _octree_kernels
from rgbd_mcl.map._search_kernels import KERNEL_JIT, best_of
from rgbd_mcl.map.index import Neighbours

_KERNELS: dict[type, Any] = {
    _grid_kernels.GridArrays: _grid_kernels.find_one,
    _octree_kernels.OctreeArrays: _octree_kernels.find_one,
    _lookup_kernels.LookupArrays: _lookup_kernels.find_one,
    _field_kernels.FieldArrays: _lookup_kernels.find_one,  # the lookup's field and query, by field name
}


def find_one(
    arrays: Any, qx: float, qy: float, qz: float, radius: float, k: int, out_idx: np.ndarray,
    out_d2: np.ndarray,
) -> int:
    """Write up to k internal indices and squared distances (sorted) into the buffers; returns the count.

    Callable from Python and from compiled code; ``arrays`` is an index's ``kernel_arrays()``.
    """
    return int(_KERNELS[type(arrays)](arrays, qx, qy, qz, radius, k, out_idx, out_d2))


@overload(find_one, jit_options=cast(Any, {key: v for key, v in KERNEL_JIT.items() if key != "cache"}))
def _find_one_typed(arrays, qx, qy, qz, radius, k, out_idx, out_d2):  # type: ignore[no-untyped-def]
    kernel = _KERNELS.get(getattr(arrays, "instance_class", type(None)))
    if kernel is None:
        return None  # numba reports a typing error naming the argument types
    # the kernel's own source becomes the implementation: one call level, no reference counting
    return kernel.py_func


def best_match(
    arrays: Any, qx: float, qy: float, qz: float, radius: float, k: int, h: float, s: float, v: float,
    w: float, inv2c2: float, out_idx: np.ndarray, out_d2: np.ndarray,
) -> float:
    """min of ``match_cost`` (squared distance times ``w`` plus colour cost) over the k nearest map
    points within ``radius`` of the query, inf when there are none; the buffers are scratch.

    The grid answers without sorting (``_grid_kernels.best_match``); other indexes take the k nearest
    from ``find_one``. Callable from compiled code only.
    """
    raise NotImplementedError("best_match is compiled into kernels; call it from an njit function")


@overload(best_match, jit_options=cast(Any, {key: v for key, v in KERNEL_JIT.items() if key != "cache"}))
def _best_match_typed(arrays, qx, qy, qz, radius, k, h, s, v, w, inv2c2, out_idx, out_d2):  # type: ignore[no-untyped-def]
    cls = getattr(arrays, "instance_class", type(None))
    if cls is _grid_kernels.GridArrays:
        return _grid_kernels.best_match.py_func
    kernel = _KERNELS.get(cls)
    if kernel is None:
        return None

    def impl(arrays, qx, qy, qz, radius, k, h, s, v, w, inv2c2, out_idx, out_d2):  # type: ignore[no-untyped-def]
        n = kernel(arrays, qx, qy, qz, radius, k, out_idx, out_d2)
        return best_of(arrays.hsv, out_idx, out_d2, n, h, s, v, w, inv2c2)

    return impl


@nb.njit(**KERNEL_JIT)
def _find_batch(arrays, q, radius, k, buf_i, buf_d, out_idx, out_dist, counts):  # type: ignore[no-untyped-def]
    order = arrays.order
    for j in range(q.shape[0]):
        n = find_one(arrays, q[j, 0], q[j, 1], q[j, 2], radius, k, buf_i, buf_d)
        counts[j] = n
        for m in range(n):
            out_idx[j, m] = order[buf_i[m]]
            out_dist[j, m] = np.sqrt(buf_d[m])
        for m in range(n, k):
            out_idx[j, m] = -1
            out_dist[j, m] = np.inf


def find_batch(arrays: Any, queries: np.ndarray, radius: float, k: int) -> Neighbours:
    """One compiled call for all queries (m, 3) float32; indices come back in the original map order."""
    m = queries.shape[0]
    out_idx = np.empty((m, k), np.int64)
    out_dist = np.empty((m, k), np.float32)
    counts = np.empty(m, np.int64)
    _find_batch(arrays, queries, float(radius), int(k), np.empty(k, np.int64), np.empty(k, np.float32),
                out_idx, out_dist, counts)
    return Neighbours(out_idx, out_dist, counts)


@nb.njit(**KERNEL_JIT)
def _total_found(arrays, q, radius, k, buf_i, buf_d):  # type: ignore[no-untyped-def]
    total = 0
    for j in range(q.shape[0]):
        total += find_one(arrays, q[j, 0], q[j, 1], q[j, 2], radius, k, buf_i, buf_d)
    return total


def total_found(arrays: Any, queries: np.ndarray, radius: float, k: int) -> int:
    """Neighbours found over all queries, calling ``find_one`` as a fused kernel does (no output arrays):
    what the benchmarks time as the kernel's own cost."""
    return int(_total_found(arrays, queries, float(radius), int(k), np.empty(k, np.int64),
                            np.empty(k, np.float32)))
