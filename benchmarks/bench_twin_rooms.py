"""Colour vs geometry in the twin rooms: prints how often each likelihood prefers the look-alike room.

    .venv/bin/python benchmarks/bench_twin_rooms.py [--trials 10]
"""

import argparse
import json
from pathlib import Path

import numpy as np

from rgbd_mcl.map import build_index
from rgbd_mcl.sim.world import prepare_world
from rgbd_mcl.studies.twin_rooms import twin_contrast, twin_filter_trial


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--points", type=int, default=300)
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    out: dict[str, object] = {"trials": args.trials, "points": args.points}
    world = prepare_world(seed=0)
    index = build_index("grid", world.point_map, 0.08)
    contrast = twin_contrast(world, index, points=args.points)
    print(f"{len(contrast.frames)} route frames in the {world.scene.symmetric_rooms.first}, each scored at the "
          f"true pose and at its twin in the {world.scene.symmetric_rooms.second}")
    print("margin: log-likelihood at the truth minus at the twin (nats); ambiguous: margin < 5")
    print(f"{'likelihood':<12} {'median margin':>14} {'p10 margin':>11} {'ambiguous':>10} {'twin preferred':>15}")
    for name, m in (("geometry", contrast.geometry_margin), ("colour", contrast.color_margin)):
        print(f"{name:<12} {np.median(m):14.1f} {np.percentile(m, 10):11.1f} {np.mean(m < 5):10.1%} "
              f"{np.mean(m <= 0):14.1%}")
        out[name] = {"median_margin": float(np.median(m)), "ambiguous_or_wrong": float(np.mean(m < 5)),
                     "twin_preferred": float(np.mean(m <= 0)), "frames": len(m)}
    frames = contrast.frames[np.linspace(0, len(contrast.frames) - 1, args.trials).astype(int)]
    print(f"\nbimodal filter (half the particles in each twin room), {args.trials} frames, 20 iterations:")
    for use_color in (False, True):
        shares = [twin_filter_trial(world, index, use_color, int(f)) for f in frames]
        right = sum(s > 0.9 for s in shares)
        print(f"{'colour' if use_color else 'geometry':<12} settled in the right room {right}/{len(shares)}, "
              f"wrong room {sum(s < 0.1 for s in shares)}/{len(shares)}")
        out[f"filter_{'colour' if use_color else 'geometry'}_right"] = right
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
