"""Soak test: a long run with each execution strategy, watching memory and threads.

A small workload (50 particles x 50 points on the simulated apartment, cycling pre-rendered steps as the
thread-scaling study does) runs ``--iterations`` filter steps per strategy. It reports resident memory
(psutil if installed, else VmRSS of /proc/self/status) after the warm-up and at the end, the process's
thread count before, during and after, and for the strategies whose ranges run as Python calls the
distinct OS thread ids (native ids) and Python thread idents that ran a range: create/join starts 2 T
threads per phase, so its native ids run through the PID space (the paper's PID-limit concern) while
the number alive stays constant. Targets: RSS growth <= 5 MB, thread count constant.

    .venv/bin/python benchmarks/soak.py --iterations 100000 [--strategies serial,pool] [--threads 2]
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from itertools import islice
from pathlib import Path
from typing import Any

from rgbd_mcl.map.index import build_index
from rgbd_mcl.mcl.executor import Executor, KernelCall
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.parallel import STRATEGY_NAMES, make_executor
from rgbd_mcl.sim.episode import simulated_steps
from rgbd_mcl.sim.world import prepare_world
from rgbd_mcl.studies.system import os_thread_count, pid_max, settled_os_threads


def rss_mb() -> float:
    """Resident memory of this process, MB."""
    try:
        import psutil

        return float(psutil.Process().memory_info().rss) / 2**20
    except ImportError:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


class _ThreadIds:
    """Which threads ran a range: native ids in a bitmap over the PID space (constant memory however
    many threads come and go), Python idents in a set (they are recycled, so it stays small)."""

    def __init__(self) -> None:
        self.limit = pid_max() or 1 << 22
        self.native = bytearray(self.limit // 8 + 1)
        self.idents: set[int] = set()

    def see(self) -> None:
        tid = threading.get_native_id() % self.limit
        self.native[tid >> 3] |= 1 << (tid & 7)
        self.idents.add(threading.get_ident())

    def native_count(self) -> int:
        return sum(b.bit_count() for b in self.native)

    def clear(self) -> None:
        self.native[:] = bytes(len(self.native))
        self.idents.clear()


class _Watch:
    """An executor wrapper noting the thread of every range (prange runs inside numba: not wrapped)."""

    def __init__(self, inner: Executor, ids: _ThreadIds) -> None:
        self.inner, self.ids, self.name, self.threads = inner, ids, inner.name, inner.threads

    def run(self, call: KernelCall, start: int, end: int) -> None:
        if self.name == "prange":
            self.inner.run(call, start, end)
            return
        kernel, see = call.kernel, self.ids.see

        def noted(*args: Any) -> None:
            see()
            kernel(*args)

        self.inner.run(KernelCall(noted, call.args, call.phase), start, end)

    def close(self) -> None:
        self.inner.close()


def soak(
    strategy: str,
    threads: int,
    iterations: int,
    warmup: int,
    steps: list[Any],
    index: Any,
    T_base_camera: Any,
    start_pose: Any,
    config: FilterConfig,
    samples: int = 10,
) -> dict[str, Any]:
    ids = _ThreadIds()
    py_before, os_before = threading.active_count(), os_thread_count()
    executor = _Watch(make_executor(strategy, threads), ids)
    localizer = Localizer(index.point_map, None, T_base_camera, config, index=index, executor=executor)
    rss: list[float] = []
    t0 = time.perf_counter()
    try:
        for i in range(-warmup, iterations):
            if i == 0:
                ids.clear()
                rss_warm, os_warm, t0 = rss_mb(), settled_os_threads(os_before), time.perf_counter()
            step = steps[i % len(steps)]
            if i % len(steps) == 0:  # the end of the cycle: start again
                localizer.initialize(start_pose)
            localizer.update_observation(step.timestamp, step.T_odom_base, step.sensor)
            if i >= 0 and (i + 1) % max(1, iterations // samples) == 0:
                rss.append(rss_mb())
        wall = time.perf_counter() - t0
        os_end = settled_os_threads(os_before)  # a joined thread leaves the kernel's list a moment later
    finally:
        executor.close()
    return {
        "strategy": strategy,
        "threads": threads,
        "iterations": iterations,
        "wall_s": wall,
        "us_per_iteration": 1e6 * wall / iterations,
        "rss_warm_mb": rss_warm,
        "rss_end_mb": rss[-1],
        "rss_max_mb": max(rss),
        "rss_growth_mb": rss[-1] - rss_warm,
        "rss_samples_mb": rss,
        "os_threads_before": os_before,
        "os_threads_warm": os_warm,
        "os_threads_end": os_end,
        "os_threads_after_close": settled_os_threads(os_before),
        "py_threads_leaked": threading.active_count() - py_before,
        "native_ids": None if strategy == "prange" else ids.native_count(),
        "idents": None if strategy == "prange" else len(ids.idents),
        "pid_max": ids.limit,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--iterations", type=int, default=100_000)
    parser.add_argument("--warmup", type=int, default=1000)
    parser.add_argument("--strategies", default=",".join(STRATEGY_NAMES))
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--particles", type=int, default=50)
    parser.add_argument("--points", type=int, default=50)
    parser.add_argument("--frames", type=int, default=100, help="pre-rendered steps to cycle through")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()

    world = prepare_world(seed=0)
    config = FilterConfig(particles=args.particles, points=args.points)
    index = build_index("grid", world.point_map, config.sensor.radius)
    route = world.localization
    steps = list(islice(simulated_steps(world.camera, route, world.odometry, args.points, 0), args.frames))
    start = route.T_world_base[0]
    print(
        f"soak: {args.iterations:,} iterations per strategy after {args.warmup:,} of warm-up; "
        f"{args.particles} particles x {args.points} points, T = {args.threads}, {len(steps)} steps cycled"
    )
    print(
        f"{'strategy':<12} {'iterations':>10} {'us/it':>7} {'RSS warm MB':>11} {'RSS end MB':>10} "
        f"{'growth MB':>9} {'threads before/warm/end/closed':>30} {'native ids':>10} {'idents':>6}",
        flush=True,
    )
    rows = []
    for strategy in args.strategies.split(","):
        threads = 1 if strategy == "serial" else args.threads
        r = soak(
            strategy,
            threads,
            args.iterations,
            args.warmup,
            steps,
            index,
            world.camera.T_base_camera,
            start,
            config,
        )
        rows.append(r)
        counts = "/".join(str(r[f"os_threads_{k}"]) for k in ("before", "warm", "end", "after_close"))
        ids = "-" if r["native_ids"] is None else str(r["native_ids"])
        idents = "-" if r["idents"] is None else str(r["idents"])
        print(
            f"{strategy:<12} {r['iterations']:>10,} {r['us_per_iteration']:>7.0f} {r['rss_warm_mb']:>11.1f} "
            f"{r['rss_end_mb']:>10.1f} {r['rss_growth_mb']:>9.2f} {counts:>30} {ids:>10} {idents:>6}",
            flush=True,
        )
    print(f"pid_max {rows[0]['pid_max']:,}; targets: RSS growth <= 5 MB, threads warm == end")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
