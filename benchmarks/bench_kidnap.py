"""Kidnapped-robot recovery on the simulated apartment, one line per seed.

The robot drives the 20 m demo route with 200 tracking particles; at ``--at`` (default 40 % of the
route) it is carried to another room (rgbd_mcl.sim.kidnap) while odometry goes on as if nothing
happened. Augmented MCL (rgbd_mcl.mcl.recovery) must notice and find it again. Per seed: iterations from the
kidnapping until the error stays below 20 cm for 10 iterations, re-initialisations, injections and
false alarms (injections or re-initialisations before the kidnapping); with ``--normal`` also the false
alarms over the whole route without a kidnapping. Targets: recovered within 50 iterations in at least 9
of 10 seeds; no false alarm.

    .venv/bin/python benchmarks/bench_kidnap.py --seeds 10 [--normal] [--outlier 0.29] [--json out.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.recovery import RecoveryConfig
from rgbd_mcl.pipeline.config import LocalizerConfig, localizer_config_from_file
from rgbd_mcl.pipeline.simulated import RunOptions, localize_route
from rgbd_mcl.sim.world import prepare_world

TARGET_ITERATIONS = 50


def run_seed(seed: int, args: argparse.Namespace) -> dict[str, Any]:
    world = prepare_world(seed=seed, cache_dir=args.cache_dir)
    at = args.at if args.at is not None else int(0.4 * len(world.localization))
    recovery = RecoveryConfig(global_particles=args.recovery_particles)
    model = FilterConfig() if args.config is None else localizer_config_from_file(args.config).filter
    sensor = model.sensor if args.outlier is None else dataclasses.replace(model.sensor, outlier=args.outlier)
    base = RunOptions(LocalizerConfig(dataclasses.replace(model, particles=args.particles, points=args.points,
                                                          seed=seed, sensor=sensor), recovery=recovery))
    t0 = time.perf_counter()
    after = None if args.after is None else at + args.after
    _, kid = localize_route(
        world, RunOptions(**{**vars(base), "kidnap_at": at, "kidnap_to": args.to, "iterations": after})
    )
    row: dict[str, Any] = {
        "seed": seed,
        "kidnap_at": at,
        "recovered_after": kid["kidnap"]["recovered_after_iterations"],
        "reinitialisations": kid["recovery"]["reinitialisations"],
        "injections": kid["recovery"]["injections"],
        "false_alarms_before_kidnap": kid["recovery"]["false_alarms"],
        "max_particles": kid["recovery"]["max_particles"],
        "ate_rmse_m": kid["ate_rmse_m"],
        "kidnap_s": time.perf_counter() - t0,
    }
    if args.normal:
        t0 = time.perf_counter()
        _, normal = localize_route(world, base)
        row.update(
            normal_false_alarms=normal["recovery"]["injections"] + normal["recovery"]["reinitialisations"],
            normal_ate_rmse_m=normal["ate_rmse_m"],
            normal_iterations=normal["iterations"],
            normal_s=time.perf_counter() - t0,
        )
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0 .. n-1 (default 10)")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--at", type=int, default=None, help="kidnap iteration (default 40 %% of the route)")
    parser.add_argument("--to", default="bedroom", help="kidnap target (rgbd_mcl.sim.kidnap.KIDNAP_TARGETS)")
    parser.add_argument(
        "--after",
        type=int,
        default=None,
        help="stop this many iterations after the kidnapping (default: the route's end)",
    )
    parser.add_argument("--particles", type=int, default=200, help="tracking particles (default 200)")
    parser.add_argument(
        "--recovery-particles",
        type=int,
        default=5000,
        help="particles of a re-initialisation (default 5000, the demo's --global count)",
    )
    parser.add_argument("--points", type=int, default=300)
    parser.add_argument("--outlier", type=float, default=None,
                        help="the likelihood's floor (SensorModel.outlier; default the model's own)")
    parser.add_argument("--config", type=Path, default=None,
                        help="the filter of this configuration file (a calibration) instead of the defaults")
    parser.add_argument("--normal", action="store_true", help="also run the route without a kidnapping")
    parser.add_argument("--cache-dir", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = parser.parse_args()

    head = (
        f"{'seed':>4} {'at':>4} {'recovered_after':>15} {'reinits':>7} {'injections':>10} "
        f"{'false_alarms':>12} {'max_particles':>13} {'ATE_cm':>7} {'s':>5}"
    )
    if args.normal:
        head += f" {'normal_false_alarms':>19} {'normal_ATE_cm':>13}"
    print(head, flush=True)
    rows = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        r = run_seed(seed, args)
        rows.append(r)
        after = "never" if r["recovered_after"] is None else str(r["recovered_after"])
        line = (
            f"{r['seed']:>4} {r['kidnap_at']:>4} {after:>15} {r['reinitialisations']:>7} "
            f"{r['injections']:>10} "
            f"{r['false_alarms_before_kidnap']:>12} {r['max_particles']:>13} {100 * r['ate_rmse_m']:>7.1f} "
            f"{r['kidnap_s']:>5.0f}"
        )
        if args.normal:
            line += f" {r['normal_false_alarms']:>19} {100 * r['normal_ate_rmse_m']:>13.1f}"
        print(line, flush=True)
    ok = sum(r["recovered_after"] is not None and r["recovered_after"] <= TARGET_ITERATIONS for r in rows)
    false = sum(r["false_alarms_before_kidnap"] + r.get("normal_false_alarms", 0) for r in rows)
    print(
        f"recovered within {TARGET_ITERATIONS} iterations: {ok} of {len(rows)} seeds (target >= 90 %); "
        f"false alarms: {false} (target 0)"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
