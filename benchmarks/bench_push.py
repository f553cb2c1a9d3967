"""A push the wheels did not feel: motion adaptation's sideways part, one line per seed and push.

The robot drives the simulated apartment's 20 m route with the defaults (200 particles x 300 points); at
40 % of the route its odometry jumps ``--push`` metres to the left of the base and
goes on from there. Seen from the filter this is a robot pushed sideways whose wheels felt nothing: the
particles land that far from the truth, across the direction a slipping wheel errs. Per seed and push:
frames from the jump until the error stays below 5 cm for 10 frames, the mean error after the jump and
the frames widened, with the sideways part (the default) and without it (``sideways: false``, motion
noise widened along the travel only), in the same run; with ``--recovery`` augmented MCL runs too (5000
particles in a re-initialisation, as bench_kidnap.py) and its injections and re-initialisations are
counted.

    .venv/bin/python benchmarks/bench_push.py [--seeds 3] [--push 0.2,0.5,1.0] [--recovery] [--json push.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from rgbd_mcl.geometry import invert, matrix_from_planar, planar_from_matrix
from rgbd_mcl.mcl.adaptation import MotionAdaptation
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.recovery import RecoveryConfig, recovered_after
from rgbd_mcl.pipeline.config import LocalizerConfig
from rgbd_mcl.pipeline.simulated import RunOptions, localize_route
from rgbd_mcl.sim.world import DemoWorld, prepare_world

#: The robot counts as found again once its error stays below this for 10 frames.
FOUND_M = 0.05


def pushed(world: DemoWorld, at: int, left_m: float) -> DemoWorld:
    """``world`` whose odometry jumps ``left_m`` along the base's y axis between frames at - 1 and at."""
    o = world.odometry
    T = matrix_from_planar(o[:, 0], o[:, 1], o[:, 2])
    T_jump = matrix_from_planar(0.0, left_m, 0.0)
    T[at:] = T[at - 1] @ T_jump @ invert(T[at - 1]) @ T[at:]
    return dataclasses.replace(world, odometry=planar_from_matrix(T))


def run(world: DemoWorld, at: int, seed: int, sideways: bool, recovery: bool) -> dict[str, Any]:
    config = FilterConfig(seed=seed, motion_adaptation=MotionAdaptation(sideways=sideways))
    augmented = RecoveryConfig(global_particles=5000) if recovery else None
    records, summary = localize_route(world, RunOptions(LocalizerConfig(config, recovery=augmented)))
    errors = np.array([r.position_error_m for r in records])
    row = {"found_after": recovered_after(errors, at, FOUND_M), "mean_error_after_m": float(errors[at:].mean()),
           "ate_rmse_m": summary["ate_rmse_m"], "widened_frames": summary["widened_frames"]}
    if recovery:
        row.update({k: summary["recovery"][k] for k in ("injections", "reinitialisations")})
    return row


def said(row: dict[str, Any]) -> str:
    text = f"{row['found_after']}, {100 * row['mean_error_after_m']:.1f} cm, {row['widened_frames']}"
    return text + (f", {row['injections']}/{row['reinitialisations']}" if "injections" in row else "")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=3, help="apartment and filter seeds 0 .. n-1 (default 3)")
    p.add_argument("--push", default="0.2,0.5,1.0", help="sideways jumps, m (default 0.2,0.5,1.0)")
    p.add_argument("--recovery", action="store_true", help="with augmented MCL (rgbd_mcl.mcl.recovery)")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args()
    pushes = [float(v) for v in args.push.split(",")]
    print(f"{'seed':>4} {'push_m':>6}  found after (frames), mean error after, widened frames"
          + (", injections/re-initialisations" if args.recovery else ""))
    rows = []
    for seed in range(args.seeds):
        world = prepare_world(seed=seed)
        at = int(0.4 * len(world.localization))
        for push in pushes:
            row: dict[str, Any] = {"seed": seed, "push_m": push, "at": at}
            for name, sideways in (("sideways", True), ("travel_only", False)):
                row[name] = run(pushed(world, at, push), at, seed, sideways, args.recovery)
            rows.append(row)
            print(f"{seed:>4} {push:>6.2f}  sideways: {said(row['sideways'])}   travel only: "
                  f"{said(row['travel_only'])}", flush=True)
            if args.json is not None:
                args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
