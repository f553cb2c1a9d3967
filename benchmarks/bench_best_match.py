"""The correction kernel alone on the workload of ``rgbd-mcl bench threads``: ns per particle-point pair.

The filter runs on the simulated apartment (seed 0, 200 particles x 500 points, grid index, the bench's
route) and the arguments of every correction call after a warm-up are kept; then the fused likelihood
kernel (``_likelihood_kernels.log_likelihood``, which calls ``best_match`` once per pair) is timed on
those calls, one thread, all particles at once, several rounds. It prints the median over rounds of the
ns per pair in CPU time of this thread (``thread_time``: what another process's load does not stretch as
much as wall time) and in wall time, and a checksum of the log-likelihoods, which must not change when
the search is made faster. Run it with another tree's interpreter to compare (same machine, back to back):

    .venv/bin/python benchmarks/bench_best_match.py [--calls 40] [--rounds 7] [--index grid]
"""

from __future__ import annotations

import argparse
import hashlib
import time
from itertools import islice
from typing import Any

import numpy as np

from rgbd_mcl.map.index import build_index
from rgbd_mcl.mcl.executor import KernelCall, SerialExecutor
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.pipeline.run import feed
from rgbd_mcl.sim.episode import simulated_steps
from rgbd_mcl.sim.world import prepare_world

WARMUP = 20


class _Keep(SerialExecutor):
    """Runs every phase serially and keeps a copy of each correction call's arguments."""

    def __init__(self) -> None:
        super().__init__(1)
        self.calls: list[KernelCall] = []

    def run(self, call: KernelCall, start: int, end: int) -> None:
        if call.phase == "correct":
            args = tuple(a.copy() if isinstance(a, np.ndarray) else a for a in call.args)
            self.calls.append(KernelCall(call.kernel, args, call.phase))
        call(start, end)


def correction_calls(index_name: str, calls: int, particles: int, points: int) -> list[KernelCall]:
    """The correction calls of iterations WARMUP .. WARMUP + calls of the bench's workload."""
    world = prepare_world(seed=0)
    index = build_index(index_name, world.point_map, FilterConfig().sensor.radius)
    steps = list(islice(simulated_steps(world.camera, world.localization, world.odometry, points, 0),
                        WARMUP + calls))
    keep = _Keep()
    config = FilterConfig(particles=particles, points=points, seed=0)
    localizer = Localizer(index.point_map, None, world.camera.T_base_camera, config, index=index, executor=keep)
    localizer.initialize(world.localization.T_world_base[0])
    for step in steps:
        feed(localizer, step)
    return keep.calls[WARMUP:]


def time_calls(calls: list[KernelCall], rounds: int) -> dict[str, Any]:
    """Median ns per pair (thread CPU time and wall time) over rounds, and a digest of the outputs."""
    out_index = len(calls[0].args) - 1  # the output array is the last argument
    n = calls[0].args[1].shape[1]
    pairs = sum(c.args[3].shape[0] for c in calls) * n
    calls[0](0, n)  # compile (or load from cache) outside the timing
    cpu, wall = [], []
    for _ in range(rounds):
        c0, w0 = time.thread_time(), time.perf_counter()
        for call in calls:
            call(0, n)
        cpu.append((time.thread_time() - c0) * 1e9 / pairs)
        wall.append((time.perf_counter() - w0) * 1e9 / pairs)
    digest = hashlib.sha1(b"".join(c.args[out_index].tobytes() for c in calls)).hexdigest()[:16]
    return {"pairs": pairs, "cpu_ns": float(np.median(cpu)), "wall_ns": float(np.median(wall)),
            "cpu_min_ns": float(np.min(cpu)), "digest": digest}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=40, help="correction calls timed (one per iteration)")
    parser.add_argument("--rounds", type=int, default=7, help="times every call is repeated")
    parser.add_argument("--index", default="grid", help="neighbour index (grid, octree, lookup)")
    parser.add_argument("--particles", type=int, default=200)
    parser.add_argument("--points", type=int, default=500)
    args = parser.parse_args()
    calls = correction_calls(args.index, args.calls, args.particles, args.points)
    r = time_calls(calls, args.rounds)
    print(f"correction kernel, index {args.index}, {args.particles} particles x {args.points} points, "
          f"{len(calls)} calls x {args.rounds} rounds, {r['pairs']:,} pairs per round")
    print(f"ns per pair: {r['cpu_ns']:.1f} thread CPU (min {r['cpu_min_ns']:.1f}), {r['wall_ns']:.1f} wall "
          f"(medians over rounds); log-likelihood digest {r['digest']}")


if __name__ == "__main__":
    main()
