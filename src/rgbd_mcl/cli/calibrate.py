"""``rgbd-mcl calibrate``: fit the sensor model (and the motion noise) to a recording with ground truth,
writing a configuration file that ``rgbd-mcl localize --config`` takes (rgbd_mcl.pipeline.calibration)."""

from __future__ import annotations

import argparse
from typing import Any

from rgbd_mcl._limits import MAX_DEPTH_LIMIT_M, MIN_DEPTH_LIMIT_M
from rgbd_mcl.cli import validate
from rgbd_mcl.cli.inputs import add_frame_arguments
from rgbd_mcl.cli.options import INDEX_NAMES, add_dataset_arguments, open_dataset_from_args
from rgbd_mcl.errors import ConfigError


def run_calibrate(args: argparse.Namespace) -> int:
    import dataclasses
    import sys

    import numpy as np
    import yaml
    from tqdm import tqdm

    from rgbd_mcl._files import creating
    from rgbd_mcl.cli.options import default_max_particles
    from rgbd_mcl.map.disk_cache import read_map_cached
    from rgbd_mcl.mcl.filter import FilterConfig
    from rgbd_mcl.mcl.kld import KLDConfig
    from rgbd_mcl.pipeline.calibration import CalibrationOptions, calibrate
    from rgbd_mcl.pipeline.config import YAML_SUFFIXES, LocalizerConfig
    from rgbd_mcl.pipeline.localize import dataset_odometry, localize
    from rgbd_mcl.trajectory import read_tum

    validate.input_file(args.map, "--map", "map file")
    validate.input_file(args.odometry, "--odometry", "trajectory file")
    validate.output_file(args.output, "--output")
    validate.utf8_names(("DATASET", args.dataset), ("--map", args.map), ("--odometry", args.odometry),
                        ("--output", args.output))
    if args.output.suffix.lower() not in YAML_SUFFIXES:  # localize --config reads other names as JSON
        raise ConfigError(f"--output {args.output}: expected a .yaml or .yml name (the file is YAML)")
    config = FilterConfig(state=args.state, particles=args.particles, points=args.points, seed=args.seed)
    dataset = open_dataset_from_args(args)
    gt = dataset.groundtruth()
    if gt is None:
        raise ConfigError(f"{args.dataset}: no ground truth; give --groundtruth (in the map's frame)")
    point_map = read_map_cached(args.map, drop_non_finite=True)
    odometry = read_tum(args.odometry) if args.odometry is not None else None
    T_odom = None
    if odometry is not None or dataset.odometry() is not None:
        T_odom = dataset_odometry(dataset, odometry)
    start = np.asarray(gt[0], np.float64)

    def run(candidate: FilterConfig, initial_pose: Any = None) -> Any:
        """The recording localized under ``candidate``, from ``initial_pose`` (None: a global start)."""
        return localize(dataset, point_map, config=LocalizerConfig(filter=candidate, index=args.index,
                                                                    max_depth=args.max_depth),
                        odometry=odometry, initial_pose=initial_pose, up=args.up or "z")

    def run_filter(candidate: FilterConfig) -> dict[str, Any]:
        return run(candidate, start).summary

    def run_search(candidate: FilterConfig) -> list[float]:
        """A global start as `localize --global` makes it: KLD sampling from its maximum."""
        bounds = KLDConfig(candidate.particles, default_max_particles(candidate.particles))
        return [r.position_error_m for r in run(dataclasses.replace(candidate, adaptive=bounds)).records]

    def frames_bar(frames: Any, total: int) -> Any:
        return tqdm(frames, total=total, desc="calibrate: frames", unit="frame", dynamic_ncols=True,
                    leave=False, disable=not sys.stderr.isatty())

    options = CalibrationOptions(every=args.every, runs=args.runs if T_odom is not None else 0,
                                 search_runs=args.search_runs)
    result = calibrate(dataset, point_map, config, T_odom=T_odom, options=options, index=args.index,
                       max_depth=args.max_depth, run_filter=run_filter, run_search=run_search, progress=print,
                       frames_bar=frames_bar)
    document = result.document()
    document["calibration"]["command"] = {"dataset": str(args.dataset), "map": str(args.map),
                                          "odometry": None if args.odometry is None else str(args.odometry)}
    text = ("# rgbd-mcl calibrate: the filter's sensor model fitted to a recording with ground truth.\n"
            "# Use it with: rgbd-mcl localize ... --config " + str(args.output) + "\n")
    with creating(args.output) as tmp:
        tmp.write_text(text + yaml.safe_dump(document, sort_keys=False, default_flow_style=None), encoding="utf-8")
    sensor = dataclasses.asdict(result.config.sensor)
    print(f"calibrate: wrote {args.output}: map_sigma {100 * sensor['map_sigma']:.2f} cm, depth_sigma_quadratic "
          f"{1000 * sensor['depth_sigma_quadratic']:.2f} mm/m^2, outlier {sensor['outlier']:.2f}, sigma_color "
          f"{sensor['sigma_color']:.3f}, effective_points {sensor['effective_points']:.1f}")
    if T_odom is None:
        print("calibrate: no odometry, so the motion noise and the tempering over whole runs were not fitted "
              "(give --odometry)")
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "calibrate", help="fit the sensor model and motion noise to a recording with ground truth (-> --config)")
    p.add_argument("dataset", help="TUM folder, ROS 1 .bag or ROS 2 bag folder, with ground truth in the map's frame")
    p.add_argument("--map", required=True, type=validate.path_arg, help="coloured point map (.ply, .pcd, .npz, .las, .laz), metres")
    p.add_argument("-o", "--output", required=True, type=validate.new_file_arg, help="configuration file to write (YAML; new)")
    p.add_argument("--odometry", type=validate.path_arg, default=None,
                   help="TUM file of T_odom_base (default: the dataset's own): fits the motion noise and "
                        "the tempering over whole runs")
    p.add_argument("--state", choices=("planar", "6dof"), default="planar", help="filter state (default planar)")
    p.add_argument("--particles", type=validate.PARTICLES, default=200, help="particles of the runs (default 200)")
    p.add_argument("--points", type=validate.POINTS, default=300,
                   help="points per frame the filter will use (default 300): the tempering depends on it")
    p.add_argument("--seed", type=validate.SEED, default=0, help="seed of the first run (default 0)")
    p.add_argument("--every", type=validate.POSITIVE, default=2, help="use every N-th frame (default 2)")
    p.add_argument("--runs", type=validate.whole(1, 100), default=2, help="filter runs per tempering candidate (default 2)")
    p.add_argument("--search-runs", type=validate.whole(0, 100), default=10,
                   help="global starts per colour noise of the search check, for a mounted camera (default 10; "
                        "0: none): the colour noise is widened until every start finds the robot")
    p.add_argument("--index", choices=INDEX_NAMES, default="grid", help="neighbour-search index (default grid)")
    p.add_argument("--max-depth", type=validate.number(MIN_DEPTH_LIMIT_M, MAX_DEPTH_LIMIT_M), default=None,
                   help="ignore depth readings beyond this (m)")
    add_dataset_arguments(p)
    add_frame_arguments(p)
    p.set_defaults(run=run_calibrate)
