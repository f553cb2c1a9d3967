"""The correction on the GPU (``--strategy cuda``) against the CPU path, particles x points per second.

    .venv/bin/pip install -e '.[gpu]'
    .venv/bin/python benchmarks/bench_gpu.py [--particles 200,1000,10000,100000,1000000] [--points 500]
        [--index grid,lookup] [--threads N (default all cores)] [--repeats 3] [--out results/gpu-STAMP.json]

One run times, for each index and particle count, the whole correction phase as the filter sees it
(``executor.run(likelihood_call(...))``): on the CPU the pool over T threads, on the GPU the cuda
executor (poses composed on the T CPU threads, uploads, kernels, the log-likelihoods back). The map
is the simulated apartment (``rgbd-mcl demo``'s), the observation one frame of its route, the particles
a tracking cloud around the true pose (5 cm, 3 degrees). Each cell also checks the GPU against the
CPU: the largest relative difference of the log-likelihoods, and whether the best match costs of the
first ``--check-particles`` particles are bit-identical. Medians of ``--repeats`` runs after a warm-up.

Without a GPU it refuses (exit 2); ``--allow-simulator`` with NUMBA_ENABLE_CUDASIM=1 runs it on numba's
simulator as a smoke test of the script (tiny sizes only; its timings mean nothing).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rgbd_mcl.errors import RgbdMclError


def _ints(text: str) -> list[int]:
    return [int(v) for v in text.split(",") if v]


def median_ms(executor: Any, call: Any, n: int, repeats: int) -> float:
    """Median wall time (ms) of ``executor.run(call, 0, n)``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        executor.run(call, 0, n)
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def tracking_states(T_world_base: np.ndarray, n: int, seed: int) -> np.ndarray:
    """Planar particles (3, n) around T_world_base: 5 cm in x and y, 3 degrees in yaw."""
    rng = np.random.default_rng(seed)
    x, y = T_world_base[0, 3], T_world_base[1, 3]
    yaw = np.arctan2(T_world_base[1, 0], T_world_base[0, 0])
    return np.ascontiguousarray(np.stack([x + rng.normal(0, 0.05, n), y + rng.normal(0, 0.05, n),
                                          yaw + rng.normal(0, np.deg2rad(3.0), n)]))


def bench(args: argparse.Namespace) -> dict[str, Any]:
    from rgbd_mcl.gpu import require_cuda
    from rgbd_mcl.gpu._cpu_kernels import best_costs
    from rgbd_mcl.map.index import build_index
    from rgbd_mcl.mcl.likelihood import SensorModel, likelihood_call
    from rgbd_mcl.parallel import PoolExecutor, available_cores, make_executor
    from rgbd_mcl.sim.episode import simulated_steps
    from rgbd_mcl.sim.world import prepare_world

    cuda = require_cuda()
    from numba import config

    if config.ENABLE_CUDASIM and not args.allow_simulator:
        raise RgbdMclError("bench_gpu: NUMBA_ENABLE_CUDASIM is set: timings on the simulator mean nothing "
                           "(--allow-simulator runs it anyway, as a smoke test)")
    device = "numba CUDA simulator" if config.ENABLE_CUDASIM else str(cuda.get_current_device().name)
    threads = args.threads or available_cores()
    world = prepare_world(seed=args.seed, quick=args.quick)
    model = SensorModel()
    step = next(iter(simulated_steps(world.camera, world.localization, world.odometry, args.points, args.seed)))
    obs = step.sensor.subset(args.points, np.random.default_rng(args.seed))
    T_bc = world.camera.T_base_camera
    print(f"bench_gpu: {device}; CPU pool T={threads}; {len(world.point_map):,} map points, "
          f"{len(obs)} points per particle, k={model.k}, R={model.radius} m", flush=True)
    records = []
    with PoolExecutor(threads) as cpu, make_executor("cuda", threads) as gpu:
        for index_name in args.index.split(","):
            index = build_index(index_name, world.point_map, model.radius)
            for n in args.particles:
                states = tracking_states(step.T_map_base_true, n, args.seed)
                out_cpu, out_gpu = np.empty(n), np.empty(n)
                call_cpu = likelihood_call(index, model, T_bc, obs, states, out_cpu)
                call_gpu = likelihood_call(index, model, T_bc, obs, states, out_gpu)
                gpu.run(call_gpu, 0, n)  # warm-up: compiles the kernels, uploads the map
                cpu.run(call_cpu, 0, n)
                cpu_ms = median_ms(cpu, call_cpu, n, args.repeats)
                gpu_ms = median_ms(gpu, call_gpu, n, args.repeats)
                rel = np.abs(out_gpu - out_cpu) / np.maximum(np.abs(out_cpu), 1e-300)
                few = np.ascontiguousarray(states[:, : args.check_particles])
                a = call_cpu.args
                ref = np.empty((few.shape[1], len(obs)))
                best_costs(a[0], few, a[2], a[3], a[4], a[5], a[6], a[7], a[8], ref)
                dev = gpu.correction.best_costs(a[0], few, a[2], a[3], a[4], a[5], a[6], a[7], a[8])
                pairs = n * len(obs)
                rec = {"index": index_name, "particles": n, "points": len(obs), "threads": threads,
                       "cpu_ms": cpu_ms, "gpu_ms": gpu_ms, "cpu_pairs_per_s": pairs / cpu_ms * 1e3,
                       "gpu_pairs_per_s": pairs / gpu_ms * 1e3, "speedup": cpu_ms / gpu_ms,
                       "max_rel_diff": float(rel.max()), "costs_identical": bool(np.array_equal(ref, dev)),
                       "checked_particles": int(few.shape[1])}
                records.append(rec)
                print(f"{index_name:6s} N={n:>9,} cpu {cpu_ms:10.2f} ms {rec['cpu_pairs_per_s']:10.3g} pairs/s | "
                      f"gpu {gpu_ms:9.2f} ms {rec['gpu_pairs_per_s']:10.3g} pairs/s | x{rec['speedup']:7.1f} | "
                      f"max rel diff {rec['max_rel_diff']:.1e}, costs identical: {rec['costs_identical']}",
                      flush=True)
                write(args.out, device, threads, records)  # after every cell: a long run keeps its rows
    return {"device": device, "threads": threads, "records": records}


def write(path: Path, device: str, threads: int, records: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"device": device, "cpu_threads": threads, "cpu_count": os.cpu_count(),
                               "records": records}, indent=1))
    tmp.replace(path)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--particles", type=_ints, default=[200, 1000, 10_000, 100_000, 1_000_000])
    p.add_argument("--points", type=int, default=500)
    p.add_argument("--index", default="grid,lookup", help="comma list of grid,lookup")
    p.add_argument("--threads", type=int, default=0, help="CPU pool threads (default: all cores)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--check-particles", type=int, default=200, help="particles whose costs are compared")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="the small quick world (smoke tests)")
    p.add_argument("--out", type=Path, default=Path(time.strftime("results/gpu-%Y%m%d-%H%M%S.json")),
                   help="JSON written after every cell (default results/gpu-<time>.json); never overwritten")
    p.add_argument("--allow-simulator", action="store_true")
    args = p.parse_args(argv)
    if args.out.suffix != ".json" or args.out.exists():
        p.error(f"--out: expected a new .json file, got {args.out}")
    try:
        bench(args)
    except RgbdMclError as error:
        print(f"bench_gpu: error: {error}", file=sys.stderr)
        return 2
    print(f"bench_gpu: wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
