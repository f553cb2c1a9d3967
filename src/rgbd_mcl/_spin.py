# mypy: ignore-errors
# (numba kernels: typed by numba at compile time; rgbd_mcl.parallel is the typed API)
"""Compiled waiting for the pool's threads (rgbd_mcl.parallel): a word read again and again without the
GIL, until another thread changes it or the spins run out."""

from __future__ import annotations

import numba as nb
from numba.core import cgutils, types
from numba.extending import intrinsic

#: Reads of a word a waiting pool thread makes before it sleeps on a semaphore: about 0.5 ns each on this
#: project's machine, so 0.2 ms, longer than the Python between two phases of an iteration. A thread woken
#: from a semaphore starts 50-100 us late there; one spinning sees its phase at once.
SPINS = 400_000


@intrinsic
def acquire_load(typingctx, word, index):  # type: ignore[no-untyped-def]
    """``word[index]`` of an int64 array as an atomic load (acquire): read again on every call, where a
    plain load in a loop may be read once."""
    if not isinstance(word, types.Array) or word.ndim != 1 or word.dtype != types.int64:
        return None

    def codegen(context, builder, sig, args):  # type: ignore[no-untyped-def]
        ary = context.make_array(sig.args[0])(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, sig.args[0], ary, [args[1]], wraparound=False,
                                       boundscheck=False)
        return builder.load_atomic(ptr, "acquire", 8)

    return types.int64(word, index), codegen


@nb.njit(nogil=True, cache=True)
def spin_while(word, value, spins):  # type: ignore[no-untyped-def]
    """Read word[0] until it is not ``value``, at most ``spins`` times, without the GIL; returns it."""
    for _ in range(spins):
        now = acquire_load(word, 0)
        if now != value:
            return now
    return acquire_load(word, 0)
