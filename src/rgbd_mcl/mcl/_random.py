"""Counter-based random numbers: every draw is a pure function of (key, counter).

A particle's noise is keyed by (seed, iteration, phase) and counted by particle index and component, so
it is the same whichever thread computes it and in whatever order: results do not depend on the thread
count or schedule. The mixer is SplitMix64's finaliser (Steele, Lea and Flood 2014).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TypeVar

import numba as nb
import numpy as np

from rgbd_mcl._types import F64

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_MASK = (1 << 64) - 1


@nb.njit(inline="always", nogil=True, cache=True)
def mix64(z: np.uint64) -> np.uint64:
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@nb.njit(inline="always", nogil=True, cache=True)
def uniform(key: np.uint64, counter: np.uint64) -> float:
    """A double in [0, 1) from the top 53 bits of the mixed counter."""
    z = mix64(key + (counter + np.uint64(1)) * _GOLDEN)
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@nb.njit(inline="always", nogil=True, cache=True)
def normal(key: np.uint64, counter: np.uint64) -> float:
    """A standard normal draw (Box-Muller on two counter-derived uniforms)."""
    c = counter * np.uint64(2)
    u1 = uniform(key, c)
    u2 = uniform(key, c + np.uint64(1))
    return np.sqrt(-2.0 * np.log(1.0 - u1)) * np.cos(2.0 * np.pi * u2)


@nb.njit(nogil=True, cache=True)
def normals(key: np.uint64, start: int, count: int) -> F64:
    """``count`` normals for counters start .. start + count - 1 (tests and small batches)."""
    out = np.empty(count)
    for i in range(count):
        out[i] = normal(key, np.uint64(start + i))
    return out


def stream_key(seed: int, *words: int) -> np.uint64:
    """A 64-bit key for one random stream, e.g. ``stream_key(seed, iteration, PHASE)``."""
    z = (seed * 0x9E3779B97F4A7C15 + 0x632BE59BD9B4E019) & _MASK
    for w in words:
        z = _mix_py((z ^ (w & _MASK)) * 0xD1B54A32D192ED03 & _MASK)
    return np.uint64(_mix_py(z))


def _mix_py(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def generator(seed: int, *words: int) -> np.random.Generator:
    """A numpy Generator for one-off, main-thread draws (initial particles, recovery's global draws); the
    filter's per-iteration draws take the same numbers from ``drawn``."""
    return np.random.Generator(np.random.Philox(key=int(stream_key(seed, *words))))


T = TypeVar("T")
_THREAD = threading.local()


def drawn(draw: Callable[[np.random.Generator], T], seed: int, *words: int) -> T:
    """``draw(generator(seed, *words))``, the same numbers, on this thread's own Philox re-keyed: a
    fresh one gathers entropy it never uses (12 us, twice in a filter iteration of 1 ms). The generator
    is reused by the next call, so ``draw`` must not keep it."""
    if not hasattr(_THREAD, "philox"):
        _THREAD.philox = np.random.Philox(key=0)
        _THREAD.generator = np.random.Generator(_THREAD.philox)
        # a fresh stream's state; the setter copies it, so one per thread serves every call
        _THREAD.key = np.zeros(2, np.uint64)
        _THREAD.state = {"bit_generator": "Philox", "state": {"counter": np.zeros(4, np.uint64), "key": _THREAD.key},
                         "buffer": np.zeros(4, np.uint64), "buffer_pos": 4, "has_uint32": 0, "uinteger": 0}
    _THREAD.key[0] = stream_key(seed, *words)
    _THREAD.philox.state = _THREAD.state
    return draw(_THREAD.generator)
