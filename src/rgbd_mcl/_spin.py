# mypy: ignore-errors
# (numba kernels: typed by numba at compile time; rgbd_mcl.parallel is the typed API)
"""Compiled waiting for the pool's threads (rgbd_mcl.parallel): a counter read again and again without
the GIL until it reaches a target, or the spins run out."""

from __future__ import annotations

import numba as nb
from numba.core import cgutils, types
from numba.extending import intrinsic

#: Reads of a counter a waiting pool thread makes before it sleeps on a semaphore: about 0.5 ns each on
#: this project's machine, so 0.2 ms, longer than the Python between two phases of an iteration. A thread
#: woken from a semaphore starts 50-100 us late there; one spinning sees its phase at once.
SPINS = 400_000
#: Reads a worker goes on making once its phase is posted (about 10 us here), so that the caller, which
#: posted it holding the GIL, is inside its own first kernel and without the GIL when the worker asks for
#: it: a thread that asks for a GIL another holds sleeps, and wakes as late as from a semaphore.
GRACE = 20_000


def _word_pointer(context, builder, sig, args):  # type: ignore[no-untyped-def]
    ary = context.make_array(sig.args[0])(context, builder, args[0])
    return cgutils.get_item_pointer(context, builder, sig.args[0], ary, [args[1]], wraparound=False,
                                    boundscheck=False)


@intrinsic
def acquire_load(typingctx, word, index):  # type: ignore[no-untyped-def]
    """``word[index]`` of an int64 array as an atomic load (acquire): read again on every call, where a
    plain load in a loop may be read once."""
    if not isinstance(word, types.Array) or word.ndim != 1 or word.dtype != types.int64:
        return None

    def codegen(context, builder, sig, args):  # type: ignore[no-untyped-def]
        return builder.load_atomic(_word_pointer(context, builder, sig, args), "acquire", 8)

    return types.int64(word, index), codegen


@intrinsic
def release_store(typingctx, word, index, value):  # type: ignore[no-untyped-def]
    """``word[index] = value`` of an int64 array as an atomic store (release)."""
    if not isinstance(word, types.Array) or word.ndim != 1 or word.dtype != types.int64:
        return None

    def codegen(context, builder, sig, args):  # type: ignore[no-untyped-def]
        value = context.cast(builder, args[2], sig.args[2], types.int64)
        builder.store_atomic(value, _word_pointer(context, builder, sig, args), "release", 8)
        return context.get_dummy_value()

    return types.none(word, index, value), codegen


@nb.njit(nogil=True, cache=True)
def wait_until(word, target, spins, grace, post, posted):  # type: ignore[no-untyped-def]
    """Without the GIL: first post[0] = posted when ``posted`` > 0 (so that a thread waiting on ``post``
    finds the GIL free), then read word[0] until it reaches ``target``, at most ``spins`` times, and
    once it has, ``grace`` times more; returns word[0]."""
    if posted > 0:
        release_store(post, 0, posted)
    for _ in range(spins):
        now = acquire_load(word, 0)
        if now >= target:
            for _ in range(grace):
                acquire_load(word, 0)
            return now
    return acquire_load(word, 0)
