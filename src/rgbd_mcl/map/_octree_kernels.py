# mypy: ignore-errors
# (numba kernels: typed by numba at compile time; the public wrappers are the typed API)
"""Compiled build and search of a linear octree over Morton-sorted points.

Nodes are stored in depth-first preorder, each with its tight bounding box, its run [first, first +
count) of the sorted points and ``skip``, the index of the next node after its subtree. The search is
then a stackless loop (no per-query allocation, safe to call from any thread): descend into a node
(i + 1) when its box is closer than the current bound, else jump to ``skip``. A node is a leaf when
``skip == i + 1``. Chains of single-child nodes are collapsed, so internal nodes have 2-8 children.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from rgbd_mcl._types import F32, I32, I64
from rgbd_mcl.map._search_kernels import (
    HIST,
    KERNEL_JIT,
    SCRATCH,
    STREAM_K,
    U,
    finish,
    gap,
    scan_run,
    search_r2,
    source_stamp,
    stack_array,
)

MORTON_BITS = 21  # per axis: 63-bit codes


class OctreeArrays(NamedTuple):
    """Kernel arrays of an octree (the ``kernel_arrays()`` tuple).

    ``boxes`` (nn, 6) float32 is each node's (min xyz, max xyz); ``nodes`` (nn, 3) int32 its
    (first, count, skip); node 0 is the root.
    """

    xyz: F32
    hsv: F32
    order: I64  # internal -> original map index
    boxes: F32
    nodes: I32
    stamp: np.ndarray  # source_stamp(): recompiles cached callers when a kernel changes


#: The ``stamp`` field of every ``OctreeArrays``: this file and the shared kernels.
STAMP = source_stamp(__file__)


@nb.njit(**KERNEL_JIT)
def find_one(arrays, qx, qy, qz, radius, k, out_idx, out_d2):  # type: ignore[no-untyped-def]
    """Up to k internal indices within ``radius`` of (qx, qy, qz), sorted by (d^2, original index)."""
    order, boxes, nodes = arrays.order, arrays.boxes, arrays.nodes
    flat = arrays.xyz.reshape(arrays.xyz.size)  # a view: 1-d indexing needs no stride multiply
    if k < 1:
        return 0
    r2 = search_r2(radius)
    qxf, qyf, qzf = np.float32(qx), np.float32(qy), np.float32(qz)
    if np.isnan(qxf) or np.isnan(qyf) or np.isnan(qzf):
        return 0  # NaN would pass every box test
    stream = k <= STREAM_K or k > SCRATCH // 2
    sd, sd2 = stack_array(SCRATCH, np.float32), stack_array(SCRATCH, np.float32)
    si, si2 = stack_array(SCRATCH, np.int64), stack_array(SCRATCH, np.int64)
    bk, hist = stack_array(SCRATCH, np.uint8), stack_array(HIST, np.int64)
    n, thr = 0, r2  # streaming: count held, acceptance bound (d2 < thr)
    m, bound = 0, np.nextafter(r2, np.float32(0.0))  # scratch: count held, bound (d2 <= bound)
    nn = U(nodes.shape[0])
    i = U(0)
    while i < nn:
        gx = gap(qxf, boxes[i, 0], boxes[i, 3])
        gy = gap(qyf, boxes[i, 1], boxes[i, 4])
        gz = gap(qzf, boxes[i, 2], boxes[i, 5])
        # box bounds are point coordinates, so the box distance never exceeds a member's distance
        if gx * gx + gy * gy + gz * gz > (thr if stream else bound):
            i = U(nodes[i, 2])
            continue
        if U(nodes[i, 2]) == i + U(1):
            s = nodes[i, 0]
            n, thr, m, bound = scan_run(flat, order, s, s + nodes[i, 1], qxf, qyf, qzf, stream, k, out_idx,
                                        out_d2, n, thr, sd, si, bk, m, bound, sd2, si2, hist)
        i += U(1)
    if stream:
        return n
    return finish(sd, si, bk, m, k, bound, order, sd2, si2, hist, out_idx, out_d2)


@nb.njit(inline="always", cache=True)
def _top_bit(x):  # type: ignore[no-untyped-def]
    b = 0
    while (x >> np.uint64(b + 1)) != np.uint64(0):
        b += 1
    return b


@nb.njit(nogil=True, cache=True)
def build(codes, xyz, bucket):  # type: ignore[no-untyped-def]
    """Preorder nodes over points already sorted by Morton ``codes`` (uint64); returns (boxes, nodes)."""
    n = codes.shape[0]
    cap = 2 * n + 1  # collapsed chains: every internal node has >= 2 children
    first = np.empty(cap, np.int32)
    count = np.empty(cap, np.int32)
    parent = np.empty(cap, np.int64)
    leaf = np.zeros(cap, np.bool_)
    stack = np.empty((8 * 64 + 8, 3), np.int64)  # (first, count, parent); depth <= 21, 8 per level
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, n, -1
    top = 1
    nn = 0
    lo = np.empty(9, np.int64)
    while top > 0:
        top -= 1
        f, c, par = stack[top, 0], stack[top, 1], stack[top, 2]
        node = nn
        nn += 1
        first[node], count[node], parent[node] = f, c, par
        diff = codes[f] ^ codes[f + c - 1]
        if c <= bucket or diff == np.uint64(0):
            leaf[node] = True  # small enough, or all points share one finest cell (duplicates)
            continue
        # split on the highest 3-bit group where the run's codes differ (lower groups are shared)
        shift = np.uint64(3 * (_top_bit(diff) // 3))
        j = f
        for octant in range(8):
            lo[octant] = j
            while j < f + c and ((codes[j] >> shift) & np.uint64(7)) == np.uint64(octant):
                j += 1
        lo[8] = f + c
        # push in reverse so octant 0 is visited first: children follow in Morton order
        for octant in range(7, -1, -1):
            if lo[octant + 1] > lo[octant]:
                stack[top, 0], stack[top, 1], stack[top, 2] = lo[octant], lo[octant + 1] - lo[octant], node
                top += 1

    size = np.ones(nn, np.int64)
    boxes = np.empty((nn, 6), np.float32)
    for node in range(nn):
        boxes[node, :3] = np.inf
        boxes[node, 3:] = -np.inf
        if leaf[node]:
            for p in range(first[node], first[node] + count[node]):
                for a in range(3):
                    boxes[node, a] = min(boxes[node, a], xyz[p, a])
                    boxes[node, 3 + a] = max(boxes[node, 3 + a], xyz[p, a])
    # preorder: every parent precedes its children, so one reverse sweep folds subtrees upwards
    for node in range(nn - 1, 0, -1):
        par = parent[node]
        size[par] += size[node]
        for a in range(3):
            boxes[par, a] = min(boxes[par, a], boxes[node, a])
            boxes[par, 3 + a] = max(boxes[par, 3 + a], boxes[node, 3 + a])
    nodes = np.empty((nn, 3), np.int32)
    for node in range(nn):
        nodes[node, 0], nodes[node, 1], nodes[node, 2] = first[node], count[node], node + size[node]
    return boxes, nodes


def morton_codes(cells: np.ndarray) -> np.ndarray:
    """Interleave (n, 3) non-negative integer cells of < 2^21 into uint64 Morton codes (x lowest)."""
    out = np.zeros(len(cells), np.uint64)
    for axis in range(3):
        v = cells[:, axis].astype(np.uint64)
        # spread 21 bits to every third bit position
        v = (v | (v << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
        v = (v | (v << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
        v = (v | (v << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
        v = (v | (v << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
        v = (v | (v << np.uint64(2))) & np.uint64(0x1249249249249249)
        out |= v << np.uint64(axis)
    return out
