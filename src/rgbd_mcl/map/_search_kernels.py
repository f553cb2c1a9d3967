# mypy: ignore-errors
# (numba kernels: typed by numba at compile time; the public wrappers are the typed API)
"""Kernel helpers shared by the exact indexes: top-k selection of candidates, the sphere-box gap.

Results are sorted by (squared distance, original map index), so equal distances come out by map index
whatever an index's internal order is: every index, and ``find_one`` called from other kernels, is
deterministic and agrees with the others bit for bit.

Selecting the k nearest of ~40 candidates costs as much as finding them on a dense surface map, and an
insertion sort fed in scan order spends its time in mispredicted branches. So for k > ``STREAM_K`` the
candidates within the bound are appended branch-free to scratch buffers on the stack (``stack_array``),
then counting-sorted into distance buckets, and only the buckets up to the k-th item are finished by an
insertion sort that finds them nearly sorted. Small k (and k too large for the scratch) use the
streaming insertion sort, where the shrinking k-th distance rejects most candidates with one compare.

Hot loops index with unsigned integers: numba then skips the negative-index wrap-around code.
No fastmath: FMA contraction would change the rounding of squared distances (and so the results) between
indexes and against a float32 brute force; the ``inf`` padding needs IEEE semantics too.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic

#: Candidates held on the stack before the buffer is compacted to the k best (bound tightened).
SCRATCH = 256
#: Up to this k the streaming insertion sort beats collecting; above SCRATCH // 2 it is the only way.
STREAM_K = 4
#: Distance buckets of the counting sort: ~1 candidate each on 2 cm maps at R = 8 cm.
BUCKETS = 32
HIST = BUCKETS + 1  # a literal for stack_array: bucket counts plus one
#: Up to this many candidates a plain insertion sort is cheaper than the bucket pass.
SMALL = 12

U = np.uint64
#: Options of every ``find_one`` and of the loops around it. Without NRT (numba's reference counting)
#: an array taken out of the kernel-arrays tuple costs nothing; with it, two atomic operations per array
#: per call, several times a whole query. The kernels only read arrays they are handed, so NRT has no
#: work to do there. (A dict, as ``_nrt`` is an option numba's type stubs do not list.)
KERNEL_JIT: dict[str, Any] = {"nogil": True, "cache": True, "_nrt": False}


def source_stamp(*files: str) -> np.ndarray:
    """A zero-length array whose dtype names a digest of the given source files.

    Put in an index's kernel arrays, it makes their numba type change whenever a kernel changes, so a
    compiled caller cached with ``cache=True`` (the sensor model's fused kernels) recompiles instead of
    running a stale copy of ``find_one``: numba's cache only watches the caller's own file.
    """
    here = Path(__file__)
    sources = (here, here.with_name("_find.py"), *map(Path, files))  # _find.py: the dispatching overload
    digest = hashlib.sha1(b"".join(f.read_bytes() for f in sources)).hexdigest()
    return np.zeros(0, np.dtype([("v" + digest[:16], np.uint8)]))


@intrinsic
def stack_array(typingctx, size, dtype):  # type: ignore[no-untyped-def]
    """A 1-d C array of ``size`` (a literal int) items on the caller's stack, without a meminfo.

    It lives until the compiled function that calls it returns and must never escape it; it makes a
    per-query scratch buffer cost nothing, where ``np.empty`` would allocate (and need NRT).
    """
    if not isinstance(size, types.IntegerLiteral) or not isinstance(dtype, types.DTypeSpec):
        return None
    n = size.literal_value
    arrty = types.Array(dtype.dtype, 1, "C")

    def codegen(context, builder, sig, args):  # type: ignore[no-untyped-def]
        llty = context.get_data_type(dtype.dtype)
        itemsize = context.get_constant(types.intp, context.get_abi_sizeof(llty))
        ary = context.make_array(arrty)(context, builder)
        context.populate_array(
            ary, data=cgutils.alloca_once(builder, llty, size=n),
            shape=[context.get_constant(types.intp, n)], strides=[itemsize], itemsize=itemsize,
            meminfo=None,
        )
        return ary._getvalue()

    return arrty(size, dtype), codegen


@intrinsic
def flat_view(typingctx, arr):  # type: ignore[no-untyped-def]
    """The 1-d view of a C-contiguous array: ``arr.reshape(arr.size)`` without numba's reshape helper, a C
    call per use that costs a query near a surface several per cent of its time."""
    if not isinstance(arr, types.Array) or arr.layout != "C":
        return None
    outty = types.Array(arr.dtype, 1, "C")

    def codegen(context, builder, sig, args):  # type: ignore[no-untyped-def]
        src = context.make_array(sig.args[0])(context, builder, args[0])
        out = context.make_array(outty)(context, builder)
        context.populate_array(out, data=src.data, shape=[src.nitems], strides=[src.itemsize],
                               itemsize=src.itemsize, meminfo=src.meminfo, parent=src.parent)
        return impl_ret_borrowed(context, builder, outty, out._getvalue())

    return outty(arr), codegen


@intrinsic
def scalar_load(typingctx, arr, index):  # type: ignore[no-untyped-def]
    """``arr[index]`` of a 1-d array, as a load LLVM cannot turn into a vector gather: the address passes
    through an empty inline assembly statement, opaque to the vectoriser. On this project's machine (AMD
    Zen 5) a loop of scalar loads feeding vector arithmetic beside it ran the field's scoring in 0.6x the
    time of the loop gathering them (``_field_scoring``). No wrap-around, no bounds check: the caller
    keeps ``index`` inside ``arr``."""
    if not isinstance(arr, types.Array) or arr.ndim != 1 or not isinstance(index, types.Integer):
        return None

    def codegen(context, builder, sig, args):  # type: ignore[no-untyped-def]
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, sig.args[0], ary, [args[1]], wraparound=False,
                                       boundscheck=False)
        opaque = builder.asm(ir.FunctionType(ptr.type, [ptr.type]), "", "=r,0", [ptr], side_effect=False)
        return context.unpack_value(builder, sig.args[0].dtype, opaque)

    return arr.dtype(arr, index), codegen


@nb.njit(inline="always", nogil=True, cache=True)
def consider(out_idx, out_d2, n, k, thr, i, d2, order):  # type: ignore[no-untyped-def]
    """Streaming top-k: offer internal point ``i`` at ``d2``; returns the new (n, thr).

    ``thr`` is r^2 while fewer than k are held, then the k-th squared distance.
    """
    if d2 < thr:
        pass
    elif d2 == thr and n == k and order[U(i)] < order[U(out_idx[k - 1])]:
        pass  # an exact tie at the cut: keep the lower original index
    else:
        return n, thr
    key = order[U(i)]
    j = U(n if n < k else k - 1)
    while j > U(0):
        dj = out_d2[j - U(1)]
        if dj < d2 or (dj == d2 and order[U(out_idx[j - U(1)])] < key):
            break
        out_d2[j] = dj
        out_idx[j] = out_idx[j - U(1)]
        j -= U(1)
    out_d2[j] = d2
    out_idx[j] = i
    if n < k:
        n += 1
    if n == k:
        thr = out_d2[k - 1]
    return n, thr


@nb.njit(inline="always", nogil=True, cache=True)
def _insertion_sort(sd2, si2, end, order):  # type: ignore[no-untyped-def]
    """Sort sd2/si2[:end] by (d2, original index) in place."""
    for i in range(1, end):
        d = sd2[U(i)]
        ii = si2[U(i)]
        j = U(i)
        while j > U(0):
            dj = sd2[j - U(1)]
            if dj < d or (dj == d and order[U(si2[j - U(1)])] < order[U(ii)]):
                break
            sd2[j] = dj
            si2[j] = si2[j - U(1)]
            j -= U(1)
        sd2[j] = d
        si2[j] = ii


@nb.njit(inline="always", nogil=True, cache=True)
def _bucket_sort(sd, si, bk, m, k, top, order, sd2, si2, hist):  # type: ignore[no-untyped-def]
    """Sort the m scratch candidates into sd2/si2 far enough that sd2[:n] are the n = min(m, k)
    smallest, ascending by (d2, original index); ``top`` bounds every d2. Returns n."""
    if m <= SMALL:
        for i in range(m):
            sd2[U(i)] = sd[U(i)]
            si2[U(i)] = si[U(i)]
        _insertion_sort(sd2, si2, m, order)
        return min(m, k)
    scale = np.float32(BUCKETS) / top if top > 0 else np.float32(0.0)
    for b in range(HIST):
        hist[U(b)] = 0
    for i in range(m):
        b = min(U(sd[U(i)] * scale), U(BUCKETS - 1))
        bk[U(i)] = b
        hist[b + U(1)] += 1
    # bucket starts up to the cut, the bucket holding the k-th item: later ones are never needed
    cut, end = U(BUCKETS - 1), m
    for b in range(BUCKETS):
        hist[U(b + 1)] += hist[U(b)]
        if hist[U(b + 1)] >= k:
            cut, end = U(b), hist[U(b + 1)]
            break
    for i in range(m):
        b = U(bk[U(i)])
        if b <= cut:
            p = U(hist[b])
            hist[b] += 1
            sd2[p] = sd[U(i)]
            si2[p] = si[U(i)]
    # across buckets the items are already in order, so this insertion sort moves little
    _insertion_sort(sd2, si2, end, order)
    return min(m, k)


@nb.njit(inline="always", nogil=True, cache=True)
def offer(sd, si, m, i, d2, bound):  # type: ignore[no-untyped-def]
    """Append (d2, i) to the scratch if d2 <= bound; written always, so no branch to mispredict."""
    sd[U(m)] = d2
    si[U(m)] = i
    return m + (d2 <= bound)


@nb.njit(inline="always", nogil=True, cache=True)
def compact(sd, si, bk, m, k, top, order, sd2, si2, hist):  # type: ignore[no-untyped-def]
    """Scratch full: keep its k best and return (k, new bound), the bound being their k-th squared
    distance, inclusive (<=) so that exact ties can still enter."""
    n = _bucket_sort(sd, si, bk, m, k, top, order, sd2, si2, hist)
    for j in range(n):
        sd[U(j)] = sd2[U(j)]
        si[U(j)] = si2[U(j)]
    return n, sd[U(n - 1)]


@nb.njit(inline="always", nogil=True, cache=True)
def finish(sd, si, bk, m, k, top, order, sd2, si2, hist, out_idx, out_d2):  # type: ignore[no-untyped-def]
    """Write the k best of the scratch to the output buffers, sorted; returns how many."""
    n = _bucket_sort(sd, si, bk, m, k, top, order, sd2, si2, hist)
    for j in range(n):
        out_d2[j] = sd2[U(j)]
        out_idx[j] = si2[U(j)]
    return n


@nb.njit(inline="always", nogil=True, cache=True)
def scan_run(flat, order, s, e, qx, qy, qz, stream, k, out_idx, out_d2, n, thr, sd, si, bk, m, bound, sd2,
             si2, hist):  # type: ignore[no-untyped-def]
    """Offer the points [s, e) (a grid run, an octree leaf) to the streaming buffer or to the scratch;
    returns (n, thr, m, bound)."""
    i = U(s)
    while i < U(e):
        p = U(3) * i
        dx, dy, dz = flat[p] - qx, flat[p + U(1)] - qy, flat[p + U(2)] - qz
        d2 = dx * dx + dy * dy + dz * dz
        if stream:
            n, thr = consider(out_idx, out_d2, n, k, thr, np.int64(i), d2, order)
        else:
            m = offer(sd, si, m, np.int64(i), d2, bound)
            if m == SCRATCH:
                m, bound = compact(sd, si, bk, m, k, bound, order, sd2, si2, hist)
        i += U(1)
    return n, thr, m, bound


@nb.njit(inline="always", nogil=True, cache=True)
def match_cost(map_hsv, i, h, s, v, d2, w, inv2c2):  # type: ignore[no-untyped-def]
    """-log of a neighbour's match score: d2 w + c^2 inv2c2, c the hue-aware colour distance between
    internal map point ``i`` and the observed (h, s, v); colour is skipped when inv2c2 is 0.

    ``d2 * w`` is a float32 product (both float32), widened; hue, saturation and value lie in [0, 1],
    so |h - h'| needs no wrap-around beyond min(dh, 1 - dh).
    """
    e = float(d2 * w)
    if inv2c2 > 0.0:
        mh, ms, mv = map_hsv[U(i), 0], map_hsv[U(i), 1], map_hsv[U(i), 2]
        dh = abs(h - mh)
        dh = 2.0 * min(dh, 1.0 - dh) * min(s, ms)
        ds = s - ms
        dv = v - mv
        e += (dh * dh + ds * ds + dv * dv) * inv2c2
    return e


@nb.njit(inline="always", nogil=True, cache=True)
def best_of(map_hsv, idx, d2, n, h, s, v, w, inv2c2):  # type: ignore[no-untyped-def]
    """min of match_cost over the n neighbours found (inf when none)."""
    best = np.inf
    for m in range(n):
        best = min(best, match_cost(map_hsv, idx[m], h, s, v, d2[m], w, inv2c2))
    return best


@nb.njit(inline="always", nogil=True, cache=True)
def gap(q, lo, hi):  # type: ignore[no-untyped-def]
    """Distance from coordinate q to the interval [lo, hi] (0 inside)."""
    if q < lo:
        return lo - q
    if q > hi:
        return q - hi
    return q - q  # zero of q's type


@nb.njit(inline="always", nogil=True, cache=True)
def search_r2(radius):  # type: ignore[no-untyped-def]
    """The float32 acceptance bound R^2 that every index compares against (dist < R, eq. 1)."""
    r = np.float32(radius)
    return r * r
