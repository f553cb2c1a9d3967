"""How much of a filter iteration runs outside the compiled kernels (issue #22's "Python share").

On the demo's route, one Localizer per setting steps through the same simulated frames; every call of
its executor's ``run`` (where each phase's kernel runs) is timed, and what the iteration spends outside
them is Python: building the calls, the random subset, estimate and resampling bookkeeping. Per setting,
serial (one thread) then the given strategy on two threads, in one run: the median iteration and the
share and milliseconds outside the kernels, over the iterations after a warm-up.

    .venv/bin/python benchmarks/bench_python_share.py [--index grid|field|...] [--particles 200]
        [--points 500] [--strategy pool] [--iterations 270] [--json share.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from itertools import islice
from pathlib import Path
from typing import Any

from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.parallel import make_executor
from rgbd_mcl.sim.episode import simulated_steps
from rgbd_mcl.sim.world import prepare_world

WARM_UP = 30


def measure(world: Any, steps: list[Any], args: argparse.Namespace, strategy: str, threads: int) -> dict[str, Any]:
    executor = make_executor(strategy, threads)
    inside = [0.0]
    run = executor.run

    def timed(call: Any, start: int, end: int) -> None:
        t0 = time.perf_counter()
        run(call, start, end)
        inside[0] += time.perf_counter() - t0

    executor.run = timed  # type: ignore[method-assign]
    try:
        loc = Localizer(world.point_map, world.camera.intrinsics, world.camera.T_base_camera,
                        FilterConfig(particles=args.particles, points=args.points), index=args.index,
                        executor=executor)
        loc.initialize(world.localization.T_world_base[0])
        walls, kernels = [], []
        for i, step in enumerate(steps):
            inside[0] = 0.0
            t0 = time.perf_counter()
            loc.update_observation(step.timestamp, step.T_odom_base, step.sensor)
            if i >= WARM_UP:
                walls.append(time.perf_counter() - t0)
                kernels.append(inside[0])
    finally:
        executor.close()
    outside = sum(walls) - sum(kernels)
    return {"strategy": strategy, "threads": threads, "iteration_ms_median": 1000 * statistics.median(walls),
            "outside_kernels_share": outside / sum(walls), "outside_kernels_ms": 1000 * outside / len(walls),
            "iterations": len(walls)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--index", default="grid")
    p.add_argument("--particles", type=int, default=200)
    p.add_argument("--points", type=int, default=500)
    p.add_argument("--strategy", default="pool", help="the two-thread strategy (default pool)")
    p.add_argument("--iterations", type=int, default=270, help="measured iterations, after a warm-up of 30")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args()
    world = prepare_world(seed=0, progress=False)
    steps = list(islice(simulated_steps(world.camera, world.localization, world.odometry, args.points, 0),
                        WARM_UP + args.iterations))
    rows = []
    for strategy, threads in (("serial", 1), (args.strategy, 2)):
        row = {"index": args.index, "particles": args.particles, "points": args.points,
               **measure(world, steps, args, strategy, threads)}
        rows.append(row)
        print(f"{args.index} {strategy} T={threads} {args.particles}x{args.points}: {row['iteration_ms_median']:.2f} ms "
              f"per iteration (median of {row['iterations']}), outside the kernels "
              f"{100 * row['outside_kernels_share']:.1f} % ({row['outside_kernels_ms']:.2f} ms)", flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
