"""``rgbd-mcl odometry simulate``: drifting 6-DOF odometry from a ground-truth TUM trajectory."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rgbd_mcl.errors import ConfigError

_FIELDS = (
    "scale_translation",
    "scale_rotation",
    "drift_per_m",
    "trans_per_m",
    "trans_per_rad",
    "rot_per_rad",
    "rot_per_m",
)


def noise_from_args(args: argparse.Namespace) -> Any:
    """The DriftNoise the flags give: defaults, times --noise-scale, then single fields."""
    from rgbd_mcl.odometry_sim import DEFAULT_DRIFT

    noise = DEFAULT_DRIFT.scaled(args.noise_scale)
    changes: dict[str, Any] = {k: getattr(args, k) for k in _FIELDS if getattr(args, k) is not None}
    if args.drift_axis is not None:
        words = args.drift_axis.replace(",", " ").split()
        try:
            changes["drift_axis"] = tuple(float(w) for w in words)
        except ValueError as e:
            raise ConfigError(f"--drift-axis: expected 3 numbers, got {args.drift_axis!r}") from e
        if len(words) != 3:
            raise ConfigError(f"--drift-axis: expected 3 numbers, got {args.drift_axis!r}")
    return noise._replace(**changes)


def run_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from rgbd_mcl.odometry_sim import simulate_odometry_from_groundtruth
    from rgbd_mcl.trajectory import read_tum, write_tum

    gt = read_tum(args.groundtruth)
    noise = noise_from_args(args)
    odom = simulate_odometry_from_groundtruth(gt, noise, args.seed)
    write_tum(args.output, odom)
    err = np.linalg.norm(odom.positions - gt.positions, axis=1)
    print(
        f"odometry: {len(odom)} poses -> {args.output}; against the ground truth RMSE "
        f"{100 * float(np.sqrt(np.mean(err**2))):.1f} cm, final {100 * float(err[-1]):.1f} cm"
    )
    return 0


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("odometry", help="odometry tools")
    sub = parser.add_subparsers(dest="odometry_command", required=True)
    p = sub.add_parser("simulate", help="drifting odometry from ground truth (rgbd_mcl.odometry_sim)")
    p.add_argument("groundtruth", type=Path, help="ground-truth TUM trajectory")
    p.add_argument("-o", "--output", required=True, type=Path, help="odometry TUM file to write")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--noise-scale", type=float, default=1.0, help="factor on every default magnitude")
    for name in _FIELDS:
        p.add_argument(f"--{name.replace('_', '-')}", type=float, default=None, help="DriftNoise." + name)
    p.add_argument(
        "--drift-axis",
        default=None,
        help="drift rotation axis in the base frame, 'x y z' "
        "(default '0 0 1'; '0 -1 0' for a camera held upright)",
    )
    p.set_defaults(run=run_simulate)
