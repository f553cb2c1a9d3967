"""Global localization on the simulated apartment with the demo's default particle settings, per seed.

Each run is ``rgbd-mcl demo --global`` as a user starts it (no particle count given: KLD sampling
adapts the set between --min-particles and --max-particles, rgbd_mcl.mcl.kld). Per seed: the
iterations until the error stays below 20 cm for 10 iterations, the particle count at the start, at
convergence and at the end, and the final error. Target: converged within 50 iterations in at least 9 of
10 seeds.

By default the apartment is seed 0's (its map is cached) and the seed varies the filter's random streams
(initial draws, noise); ``--vary-world`` uses each seed for the apartment and odometry too, as
``demo --seed`` does (builds one map per seed, minutes each). ``--export`` runs ``rgbd-mcl localize
--global`` on a ``sim export`` recording instead (the quick route, the camera 0.6 m up on its mount, read
from its files as a user's robot is), all of its frames.

    .venv/bin/python benchmarks/bench_global.py --seeds 10 [--vary-world | --export [--slip]] [--iterations 60]
        [--json global.json] [-- DEMO OR LOCALIZE OPTIONS]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rgbd_mcl.cli import build_parser
from rgbd_mcl.cli.demo import filter_config, filter_config_on
from rgbd_mcl.mcl.recovery import recovered_after
from rgbd_mcl.pipeline.config import LocalizerConfig, read_config_file
from rgbd_mcl.pipeline.simulated import RunOptions, localize_route
from rgbd_mcl.sim.world import prepare_world

TARGET_ITERATIONS = 50
THRESHOLD_M, HOLD = 0.2, 10


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--iterations", type=int, default=TARGET_ITERATIONS + HOLD)
    p.add_argument("--vary-world", action="store_true", help="each seed's own apartment and odometry")
    p.add_argument("--export", action="store_true", help="localize --global on a sim export recording")
    p.add_argument("--slip", action="store_true", help="with --export: the export's wheels slip (sim export --slip)")
    p.add_argument("--config", type=Path, default=None,
                   help="the filter of this configuration file (a calibration) under the demo's global options, "
                        "instead of the demo's defaults")
    p.add_argument("--json", type=Path, default=None, help="write the per-seed rows here")
    p.add_argument("demo", nargs=argparse.REMAINDER, help="extra `demo` options after --")
    args = p.parse_args()
    extra = [a for a in args.demo if a != "--"]
    converged, rows = 0, []
    print("seed  converged_after  final_error_cm  wall_s  particles: start, after iterations 0-4, at convergence, final")
    folder = None
    if args.export:
        folder = Path(tempfile.mkdtemp(prefix="bench-global-")) / "robot"
        subprocess.run([sys.executable, "-m", "rgbd_mcl", "sim", "export", str(folder), "-q",
                        *(["--slip"] if args.slip else [])], check=True, stdout=subprocess.DEVNULL)
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        if folder is not None:
            t0 = time.perf_counter()
            records = localize_export(folder, seed, extra)
            errors = [r["position_error_m"] for r in records]
            counts = [r["particles"] for r in records]
            after = recovered_after(errors, 0, THRESHOLD_M, HOLD)
            ok = after is not None and after <= TARGET_ITERATIONS
            converged += ok
            first = ", ".join(str(c) for c in counts[:5])
            print(f"{seed:4d}  {after!s:>15}  {100 * errors[-1]:14.1f}  {time.perf_counter() - t0:6.1f}  "
                  f"-, [{first}], {None if after is None else counts[after]}, {counts[-1]}", flush=True)
            rows.append({"seed": seed, "converged_after": after, "within_target": ok, "final_error_m": errors[-1],
                         "iterations": len(records), "particles_final": counts[-1]})
            if args.json is not None:
                args.json.write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
            continue
        demo = build_parser().parse_args(["demo", "--global", "--seed", str(seed), *extra])
        demo.particles = demo.particles or 200  # what the demo does when --particles is not given
        world = prepare_world(seed=seed if args.vary_world else 0, voxel=demo.voxel)
        chosen = filter_config(demo) if args.config is None else filter_config_on(read_config_file(args.config), demo)
        config = dataclasses.replace(chosen, seed=seed)
        t0 = time.perf_counter()
        records, _ = localize_route(world, RunOptions(LocalizerConfig(config, index=demo.index), global_start=True,
                                                      iterations=args.iterations))
        errors = [r.position_error_m for r in records]
        after = recovered_after(errors, 0, THRESHOLD_M, HOLD)
        ok = after is not None and after <= TARGET_ITERATIONS
        converged += ok
        # a record's particle count is the set after that iteration's resampling
        start = config.adaptive.max_particles if config.adaptive else config.particles
        at = records[after].estimate.particles if after is not None else None
        first = ", ".join(str(r.estimate.particles) for r in records[:5])
        print(f"{seed:4d}  {after!s:>15}  {100 * errors[-1]:14.1f}  {time.perf_counter() - t0:6.1f}  "
              f"{start}, [{first}], {at}, {records[-1].estimate.particles}", flush=True)
        rows.append({"seed": seed, "converged_after": after, "within_target": ok, "final_error_m": errors[-1],
                     "iterations": len(records), "particles_start": start, "particles_final":
                     records[-1].estimate.particles})
        if args.json is not None:  # after every seed: an interrupted run keeps the seeds it finished
            args.json.write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    print(f"converged within {TARGET_ITERATIONS} iterations: {converged} of {args.seeds} seeds "
          f"(target >= 9 of 10)")


def localize_export(folder: Path, seed: int, extra: list[str]) -> list[dict]:
    """``rgbd-mcl localize --global`` on the export ``folder``: the run's iteration records."""
    runs = folder.parent / f"runs-{seed}"
    subprocess.run([sys.executable, "-m", "rgbd_mcl", "localize", str(folder), "--map", str(folder / "map.ply"),
                    "--odometry", str(folder / "odometry.txt"), "--base-to-camera", str(folder / "base_to_camera.txt"),
                    "--global", "--seed", str(seed), "--out", str(runs), "--no-plots", "--save-particles", "0", "-q",
                    *extra], check=True, stdout=subprocess.DEVNULL)
    lines = (runs / "latest" / "iterations.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines]


if __name__ == "__main__":
    main()
