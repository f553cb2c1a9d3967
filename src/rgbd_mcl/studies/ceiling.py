"""The machine's ceiling on two-thread scaling: the correction kernel in two processes at once against one.

Two processes share nothing but the hardware (cores, caches, memory bandwidth, the turbo budget, other
tenants), so their combined throughput over one process alone is the most two threads of one process
can gain on this machine. The pool's speed-up at T = 2 is read as a fraction of it, measured in the same
run: a fraction near 1 says the strategy loses nothing to threads, whatever the hardware gives.

A record (JSON-able, a cell of the thread-scaling study): ``strategy`` "two-process", ``threads`` 2,
``particles``, ``points``, ``index``; ``ceiling`` (the throughput ratio, at most 2 on two free cores),
``alone_ms`` and ``together_ms`` (median per kernel call), ``repeats`` per process.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from typing import Any

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.map.index import NeighbourIndex
from rgbd_mcl.mcl.likelihood import SensorModel, likelihood_call
from rgbd_mcl.mcl.observation import Observation

TWO_PROCESS = "two-process"


def _score(index: NeighbourIndex, model: SensorModel, T_base_camera: F64, obs: Observation, states: F64,
           repeats: int, barrier: Any, results: Any) -> None:
    """One process: warm the kernel, wait for the others, time ``repeats`` calls of the correction."""
    out = np.empty(states.shape[1])
    call = likelihood_call(index, model, T_base_camera, obs, states, out)
    n = states.shape[1]
    for _ in range(3):
        call(0, n)
    barrier.wait()
    times = np.empty(repeats)
    for r in range(repeats):
        t = time.perf_counter()
        call(0, n)
        times[r] = time.perf_counter() - t
    results.put(times)


def _run(processes: int, args: tuple[Any, ...]) -> list[F64]:
    ctx = mp.get_context("spawn")  # a fresh interpreter: no forked numba or thread state
    barrier, results = ctx.Barrier(processes), ctx.Queue()
    workers = [ctx.Process(target=_score, args=(*args, barrier, results), daemon=True) for _ in range(processes)]
    for w in workers:
        w.start()
    try:
        times = [results.get(timeout=600) for _ in workers]
    finally:
        for w in workers:
            w.join(timeout=30)
            if w.is_alive():
                w.terminate()
    return times


def two_process_ceiling(
    index: NeighbourIndex, model: SensorModel, T_base_camera: F64, obs: Observation, states: F64,
    seconds: float = 2.0,
) -> dict[str, Any]:
    """The throughput of two processes scoring ``states`` against ``obs`` at once over one alone (see the
    module docstring); each measurement runs about ``seconds``. Alone is measured before and after
    together, and the two averaged, so a drifting machine biases neither side."""
    out = np.empty(states.shape[1])
    call = likelihood_call(index, model, T_base_camera, obs, states, out)
    call(0, states.shape[1])
    t = time.perf_counter()
    call(0, states.shape[1])
    repeats = int(np.clip(seconds / max(time.perf_counter() - t, 1e-6), 5, 100_000))
    args = (index, model, T_base_camera, obs, states, repeats)
    alone = [_run(1, args)[0]]
    together = _run(2, args)
    alone += _run(1, args)
    return {"strategy": TWO_PROCESS, "threads": 2, "particles": int(states.shape[1]), "points": len(obs),
            "index": index.name, "ceiling": throughput_ratio(alone, together),
            "alone_ms": float(np.median(np.concatenate(alone))) * 1e3,
            "together_ms": float(np.mean([np.median(t) for t in together])) * 1e3, "repeats": repeats}


def throughput_ratio(alone: list[F64], together: list[F64]) -> float:
    """Calls per second of the processes running together (summed) over one process alone, from each
    run's per-call seconds (medians: robust to a stray preemption)."""
    one = float(np.median(np.concatenate(alone)))
    return sum(one / float(np.median(t)) for t in together)
