"""Resampling: the paper's sort-and-regenerate scheme (sec. III-B) and low-variance systematic resampling.

The paper's scheme is rank based: sort by weight, keep the best half, replace the other half by noisy
copies of the best quarter. It never looks at weight values, only their order, so it is immune to the
very peaked weights of a product likelihood; systematic resampling follows the weights themselves.
"""

from __future__ import annotations

import numpy as np

from rgbd_mcl._types import F64, I64
from rgbd_mcl.mcl import _kernels
from rgbd_mcl.mcl._random import drawn
from rgbd_mcl.mcl.executor import KernelCall

RESAMPLING_NAMES = ("paper", "systematic")
#: Random stream of systematic resampling's one offset (keyed by seed and iteration).
_SYSTEMATIC = 0x5E5


def order_by_weight(log_weights: F64) -> I64:
    """Particle indices from most to least likely; ties keep index order, so the order is deterministic."""
    return np.argsort(-np.asarray(log_weights), kind="stable")


def paper_parents(log_weights: F64, size: int | None = None) -> tuple[I64, int]:
    """Parents of a new set of ``size`` (default the old set's N) and where the regenerated part starts.

    New particle j < size/2 is the j-th best; j >= size/2 is a copy of one of the best size/4, in turn
    (a set grown beyond 2N keeps all N and copies from the best half of them).
    """
    order = order_by_weight(log_weights)
    n = order.size if size is None else size
    keep = min(order.size, n - n // 2)
    quarter = min(order.size, max(1, n // 4))
    parents = np.concatenate([order[:keep], order[np.arange(n - keep) % quarter]])
    return parents, keep


def paper_resampled(states: F64, log_weights: F64, size: int | None = None) -> tuple[F64, int]:
    """``states[:, paper_parents(log_weights, size)[0]]`` and where the regenerated copies start, in one
    compiled call (the filter's resampling phase; paper_parents is its statement in numpy)."""
    n = states.shape[1] if size is None else size
    new, keep = _kernels.paper_gather(np.ascontiguousarray(states, np.float64),
                                      np.ascontiguousarray(log_weights, np.float64), n)
    return new, int(keep)


def systematic_parents(
    log_weights: F64, seed: int, iteration: int, size: int | None = None
) -> tuple[I64, int]:
    """Low-variance resampling (Thrun et al. table 4.4): one uniform offset, ``size`` (default N) evenly
    spaced pointers.

    Returns the parents with each parent's first copy before all repeated copies, and where the repeats
    start: repeats get the regeneration noise, so copies do not stay identical."""
    w = np.exp(log_weights - np.max(log_weights))
    cdf = np.cumsum(w)
    cdf /= cdf[-1]
    n = w.size if size is None else size
    offset = drawn(np.random.Generator.random, seed, iteration, _SYSTEMATIC)
    pointers = (offset + np.arange(n)) / n
    parents = np.minimum(np.searchsorted(cdf, pointers, side="right"), w.size - 1)
    repeat = np.r_[False, parents[1:] == parents[:-1]]
    return parents[np.argsort(repeat, kind="stable")], int(n - repeat.sum())


def systematic_resampled(states: F64, log_weights: F64, seed: int, iteration: int,
                         size: int | None = None) -> tuple[F64, int]:
    """``states[:, systematic_parents(log_weights, seed, iteration, size)[0]]`` and where the repeats start,
    in one compiled call (the filter's resampling phase; systematic_parents is its statement in numpy)."""
    n = states.shape[1] if size is None else size
    offset = drawn(np.random.Generator.random, seed, iteration, _SYSTEMATIC)
    log_weights = np.asarray(log_weights, np.float64)
    new, firsts = _kernels.systematic_gather(np.ascontiguousarray(states, np.float64),
                                             np.exp(log_weights - np.max(log_weights)), offset, n)
    return new, int(firsts)


def jitter_call(states: F64, sigma: F64, key: np.uint64) -> KernelCall:
    """Gaussian ``sigma`` (D,) noise added in place to a range of ``states`` (D, N)."""
    return KernelCall(_kernels.jitter, (states, np.asarray(sigma, np.float64), key), "resample")

