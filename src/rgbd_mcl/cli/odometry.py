"""``rgbd-mcl odometry simulate``: drifting 6-DOF odometry from a ground-truth TUM trajectory."""

from __future__ import annotations

import argparse
import math
from typing import Any

from rgbd_mcl._files import creating
from rgbd_mcl.cli import validate
from rgbd_mcl.errors import ConfigError

#: Bounds of each field: a systematic scale error beyond +-50 % or a noise std beyond 10 per unit is no
#: odometry any more (and 1e308 overflows the trajectory).
_BOUNDS = {"scale_translation": (-0.5, 0.5), "scale_rotation": (-0.5, 0.5), "drift_rad_per_m": (-10.0, 10.0)}

#: OdometryNoise fields and what they mean (their defaults are printed from the library's).
_FIELDS = {
    "scale_translation": "systematic translation scale error, a fraction (0.03: 3 %% too long)",
    "scale_rotation": "systematic rotation scale error, a fraction",
    "drift_rad_per_m": "systematic rotation about --drift-axis per metre travelled, rad/m",
    "trans_m_per_m": "random translation noise per metre travelled, std in m/m",
    "trans_m_per_rad": "random translation noise per radian turned, std in m/rad",
    "rot_rad_per_rad": "random rotation noise per radian turned, std in rad/rad",
    "rot_rad_per_m": "random rotation noise per metre travelled, std in rad/m",
}


def noise_from_args(args: argparse.Namespace) -> Any:
    """The OdometryNoise the flags give: defaults, times --noise-scale, then single fields."""
    from rgbd_mcl.datasets.odometry import DEFAULT_ODOMETRY_NOISE

    noise = DEFAULT_ODOMETRY_NOISE.scaled(args.noise_scale)
    changes: dict[str, Any] = {k: getattr(args, k) for k in _FIELDS if getattr(args, k) is not None}
    if args.drift_axis is not None:
        from rgbd_mcl._validate import decimals

        try:
            changes["drift_axis"] = tuple(decimals(args.drift_axis))
        except ValueError as e:
            raise ConfigError(f"--drift-axis: expected 3 numbers, got {args.drift_axis!r}") from e
        axis = changes["drift_axis"]
        if len(axis) != 3 or not all(math.isfinite(v) for v in axis) or not any(axis):
            raise ConfigError(f"--drift-axis: expected 3 finite numbers, not all 0, got {args.drift_axis!r}")
    return noise._replace(**changes)


def run_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from rgbd_mcl.datasets.odometry import simulate_odometry
    from rgbd_mcl.trajectory import read_tum, write_tum

    validate.input_file(args.groundtruth, "groundtruth", "trajectory file")
    validate.output_file(args.output, "--output")
    gt = read_tum(args.groundtruth)
    noise = noise_from_args(args)
    odom = simulate_odometry(gt, noise, args.seed)
    with creating(args.output) as tmp:
        write_tum(tmp, odom)
    err = np.linalg.norm(odom.positions - gt.positions, axis=1)
    print(
        f"odometry: {len(odom)} poses -> {args.output}; against the ground truth RMSE "
        f"{100 * float(np.sqrt(np.mean(err**2))):.1f} cm, final {100 * float(err[-1]):.1f} cm"
    )
    return 0


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("odometry", help="odometry tools")
    sub = parser.add_subparsers(dest="odometry_command", required=True)
    p = sub.add_parser("simulate", help="drifting odometry from ground truth (rgbd_mcl.datasets.odometry)")
    p.add_argument("groundtruth", type=validate.path_arg, help="ground-truth TUM trajectory")
    p.add_argument("-o", "--output", required=True, type=validate.new_file_arg, help="odometry TUM file to write")
    p.add_argument("--seed", type=validate.SEED, default=0, help="noise seed (default 0)")
    p.add_argument("--noise-scale", type=validate.number(0.0, 100.0), default=1.0,
                   help="factor on every default magnitude below (default 1; 0: exact odometry)")
    from rgbd_mcl.datasets.odometry import DEFAULT_ODOMETRY_NOISE

    for name, meaning in _FIELDS.items():
        p.add_argument(f"--{name.replace('_', '-')}", type=validate.number(*_BOUNDS.get(name, (0.0, 10.0))),
                       default=None,
                       help=f"{meaning} (default {getattr(DEFAULT_ODOMETRY_NOISE, name):g})")
    p.add_argument(
        "--drift-axis",
        default=None,
        help="drift rotation axis in the base frame, 'x y z' "
        "(default '0 0 1'; '0 -1 0' for a camera held upright)",
    )
    p.set_defaults(run=run_simulate)
