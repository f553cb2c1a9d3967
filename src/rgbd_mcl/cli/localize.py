"""``rgbd-mcl localize``: localize a recorded dataset (TUM folder, ROS bag) in a coloured point map.

A thin shell over rgbd_mcl.pipeline.localize.localize. The run lands in ``OUT/<timestamp>/`` (``OUT/latest``
links to it once it has finished): trajectory.txt (TUM, T_map_base, one line per frame as it is
estimated), trajectory_camera.txt (T_map_camera), groundtruth.txt, groundtruth_camera.txt, odometry.txt,
iterations.jsonl and summary.json (figures, every input and the effective configuration).
"""

from __future__ import annotations

import argparse
import os
import warnings
from contextlib import closing, nullcontext
from pathlib import Path
from typing import Any

import numpy as np

from rgbd_mcl._limits import MAX_DEPTH_LIMIT_M, MIN_DEPTH_LIMIT_M
from rgbd_mcl._validate import decimals
from rgbd_mcl.cli import outputs, validate
from rgbd_mcl.cli.inputs import add_frame_arguments, evaluated_frame, inputs_record, replay_inputs
from rgbd_mcl.cli.options import (
    RESAMPLING_NAMES,
    add_dataset_arguments,
    add_execution_arguments,
    add_particle_bounds_arguments,
    check_device,
    open_dataset_from_args,
    parse_assignments,
    parse_pose,
    particle_bounds,
    show_warning,
)
from rgbd_mcl.errors import ConfigError, MapFormatError


def localizer_config(args: argparse.Namespace) -> Any:
    """The LocalizerConfig: --config YAML or JSON (a summary.json's "config" works), then --motion/--sensor
    assignments, then the single-value flags."""
    from rgbd_mcl.pipeline.config import (
        SECTIONS,
        check_config,
        localizer_config_from_document,
        read_config_file,
    )

    data: dict[str, Any] = {}
    if args.config is not None:
        data = read_config_file(args.config)
    for key, text in (("motion", args.motion), ("sensor", args.sensor)):
        if text is not None:
            values = parse_assignments(text, f"--{key}")
            check_config(values, f"--{key}", SECTIONS[key])
            data[key] = {**data.get(key, {}), **values}
    if args.no_color:
        data["sensor"] = {**data.get("sensor", {}), "use_color": False}
    for key in ("particles", "points", "state", "seed", "resampling", "index", "strategy", "threads", "max_depth"):
        value = getattr(args, key)
        if value is not None:
            data[key] = value
    bounds = particle_bounds(args, int(data.get("particles", 200)))
    if bounds is not None:
        data["adaptive"] = {**(data.get("adaptive") or {}), **bounds}
    return localizer_config_from_document(data, "options" if args.config is None else f"{args.config}: config")


def open_inputs(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """(dataset, map, odometry trajectory or None) as the options name them."""
    from rgbd_mcl.map.disk_cache import read_map_cached
    from rgbd_mcl.trajectory import read_tum

    dataset = open_dataset_from_args(args)
    # read colourless maps too: localize's own check says how to run without colour
    point_map = read_map_cached(args.map, allow_no_color=True, drop_non_finite=True)
    if len(point_map) == 0:
        raise MapFormatError(f"{args.map}: map is empty; expected at least one point (with finite coordinates)")
    odometry = read_tum(args.odometry) if args.odometry is not None else None
    return dataset, point_map, odometry


def init_sigma(text: str | None, dim: int) -> list[float] | None:
    """--init-sigma: one finite spread >= 0 per state row (3 planar, 6 for 6-DOF), bounded as the
    resampling's regeneration spreads are (a start wider than that is --global's work)."""
    if text is None:
        return None
    try:
        values = decimals(text)
    except ValueError:
        values = []
    if len(values) != dim or not all(np.isfinite(v) and v >= 0 for v in values):
        raise ConfigError(f"--init-sigma: expected {dim} finite numbers >= 0 (metres and radians, one per "
                          f"state row), got {text!r}")
    from rgbd_mcl.mcl.filter import check_regeneration_sigma

    check_regeneration_sigma("--init-sigma", values)
    return values


def initial_pose(args: argparse.Namespace, dataset: Any) -> np.ndarray | None:
    if args.global_start:
        return None
    if args.init is not None:
        return parse_pose(args.init)
    gt = dataset.groundtruth()
    if gt is not None and np.isfinite(gt[0]).all():
        print("localize: tracking from the first ground-truth pose (give --init or --global to change)")
        return np.asarray(gt[0])
    raise ConfigError("localize: no start pose; give --init 'x y z qx qy qz qw' or --global")


def check_paths(args: argparse.Namespace) -> None:
    """Inputs are regular files and outputs writable, before anything is read or computed."""
    for option, path, what in (("--map", args.map, "map file"), ("--odometry", args.odometry, "trajectory file"),
                               ("--config", args.config, "configuration file")):
        validate.input_file(path, option, what)
    if args.groundtruth is not None and os.path.lexists(args.groundtruth):  # else: looked up in the dataset too
        validate.input_file(args.groundtruth, "--groundtruth", "trajectory file")
    outputs.check_outputs(args)


def resolved_options(args: argparse.Namespace) -> tuple[Any, list[float] | None]:
    """Every option in force, before any input is read: a replayed summary's inputs and configuration
    where no flag was given, the device the strategy needs; returns the LocalizerConfig and the start's
    spread."""
    replay_inputs(args)
    if args.global_start and args.init_sigma is not None:  # the spread of a start pose --global has not
        raise ConfigError("--init-sigma: the spread about --init or the first ground-truth pose; --global starts "
                          "over the whole free floor")
    config = localizer_config(args)
    check_device(config.strategy, config.index)
    return config, init_sigma(args.init_sigma, config.filter.dim)


def run_localize(args: argparse.Namespace) -> int:
    import sys

    from tqdm import tqdm

    from rgbd_mcl._cache import announce_compilation
    from rgbd_mcl.datasets import detect_kind
    from rgbd_mcl.datasets.base import Step
    from rgbd_mcl.pipeline.config import to_document
    from rgbd_mcl.pipeline.localize import prepare
    from rgbd_mcl.pipeline.results import RunWriter, new_run_folder, running_status, write_json
    from rgbd_mcl.pipeline.run import Record

    check_paths(args)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = show_warning
        config, sigma = resolved_options(args)
        kind = args.kind or detect_kind(args.dataset)
        dataset, point_map, odometry = open_inputs(args)
        T_init = initial_pose(args, dataset)
        inputs = {**inputs_record(args, dataset, kind), "init": args.init, "global": args.global_start}
        no_mount = inputs["mount"].startswith("none")
        if args.global_start and no_mount:
            raise ConfigError(
                "--global: spreads a ground robot's base level over the map's floor, and with no --base-to-camera "
                "the camera is that base, on the floor; give --base-to-camera (where the camera sits on the robot; "
                "'0 0 0 0 0 0 1' if it is the base)")
        frame = evaluated_frame(args, kind)
        # every check a refused run fails, before its folder exists
        prepared = prepare(dataset, point_map, config=config, odometry=odometry, initial_pose=T_init,
                           init_sigma=sigma, up=args.up or "z", evaluate_frame=frame)
        summary: dict[str, Any] = {**running_status(), "command": "localize", "inputs": inputs,
                                   "config": to_document(config)}
        run_dir = new_run_folder(args.out, latest=False)
        write_json(run_dir / "summary.json", summary)
        seen: list[Record] = []
        # from here on whatever ends the run is in its summary (a reader of stdout gone away does not: cli.streams)
        with outputs.run_status(run_dir, summary, seen):
            print(f"localize: {dataset.name}, {len(dataset)} frames, map of {len(point_map):,} points -> {run_dir}")
            if no_mount:
                print("localize: no --base-to-camera given: the camera is the base (T_base_camera = identity)")
            compiling = announce_compilation("localize")
            bar = tqdm(total=len(dataset), desc="localizing", unit="frame", dynamic_ncols=True,
                       disable=args.quiet or not sys.stderr.isatty())
            with (closing(bar),
                  RunWriter(run_dir, dataset.T_base_camera) as writer,
                  outputs.run_observers(args, run_dir, "rgbd-mcl localize") as observers,
                  open_bag(args.out_bag, args.out_bag_storage or "sqlite3") as bag):

                def show(record: Record, step: Step) -> None:
                    outputs.keep(writer, seen, record, step)
                    if np.isfinite(record.position_error_m):
                        bar.set_postfix_str(f"error {100 * record.position_error_m:5.1f} cm")
                    bar.update()

                result = prepared.run(on_record=show,
                                      observers=[*observers, *([bag.observe] if bag is not None else [])])
            outputs.mark_done(run_dir, summary, result.summary, args.json)
    outputs.write_plots(args, run_dir, point_map)
    print(result_line(summary, len(result.records), frame, compiling))
    return 0


def result_line(summary: dict[str, Any], frames: int, frame: str, compiled: bool = False) -> str:
    """The run in one line: accuracy against the ground truth (in the evaluated ``frame``) and the
    odometry's when known, speed (``compiled``: the kernels compiled during the run, which its rate
    includes), and the frames that only predicted or widened their motion noise."""
    line = (f"{frames} frames, {summary['iteration_ms_median']:.1f} ms per iteration (median), "
            f"{summary['frames_per_s']:.1f} frames/s decoding included"
            + (" (and this first run's compiling of the kernels)" if compiled else ""))
    if "ate_rmse_m" in summary:
        line = (
            f"ATE RMSE {100 * summary['ate_rmse_m']:.1f} cm (max {100 * summary['ate_max_m']:.1f} cm, "
            f"{frame} frame), rotation RMSE {summary.get('rot_rmse_deg', float('nan')):.2f} deg, "
            f"yaw RMSE {summary.get('yaw_rmse_deg', float('nan')):.2f} deg; "
        ) + line
        if "odometry_ate_rmse_m" in summary:
            line += f"; odometry alone {100 * summary['odometry_ate_rmse_m']:.1f} cm"
    for key, what in (("predict_only_frames", "predicted only"),
                      ("widened_frames", "with widened motion noise (odometry disagreed)")):
        if summary[key]:
            line += f"; {summary[key]} frame{'' if summary[key] == 1 else 's'} {what}"
    if summary.get("sideways_frames"):
        line += f", {summary['sideways_frames']} of them sideways"
    return line


def open_bag(path: Path | None, storage: str = "sqlite3") -> Any:
    """The --out-bag writer (checked before the run: it never overwrites), or a context holding None."""
    if path is None:
        return nullcontext()
    from rgbd_mcl.pipeline.bag_writer import Ros2BagWriter

    return Ros2BagWriter(path, storage=storage)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("localize", help="localize a recorded dataset (TUM folder, ROS bag) in a map")
    p.add_argument("dataset", help="TUM folder, ROS 1 .bag, ROS 2 bag folder or sim[:route]")
    p.add_argument("--map", required=True, type=validate.path_arg, help="coloured point map (.ply, .pcd, .npz, .las, .laz), metres")
    p.add_argument("--out", required=True, type=validate.path_arg, help="results root; the run goes to OUT/<timestamp>/")
    p.add_argument("--json", type=validate.new_file_arg, default=None, help="also write the summary here")
    p.add_argument("--out-bag", type=validate.path_arg, default=None,
                   help="also write /amcl_pose, /particle_cloud and /tf as a ROS 2 bag in this new folder")
    p.add_argument("--out-bag-storage", choices=("sqlite3", "mcap"), default=None,
                   help="the --out-bag's storage, as rosbag2's -s (default sqlite3)")
    p.add_argument(
        "--odometry",
        type=validate.path_arg,
        default=None,
        help="TUM file of T_odom_base (default: the dataset's own; `rgbd-mcl odometry simulate`)",
    )
    start = p.add_mutually_exclusive_group()
    start.add_argument(
        "--init",
        default=None,
        metavar="'x y z qx qy qz qw'",
        help="start pose T_map_base, metres and unit quaternion xyzw (default: the first ground-truth pose)",
    )
    start.add_argument(
        "--global",
        dest="global_start",
        action="store_true",
        help="global localization over the map's free floor (6dof: a ground robot's base level on the "
        "floor; --up for a map that is not z-up); the particle count adapts (--min/--max-particles)",
    )
    p.add_argument("--init-sigma", default=None,
                   help="start spread per state row, metres and radians (default 0.05 0.05 0.052 planar; "
                        "0.05 0.05 0.02 and 0.035 rad x3 for 6dof)")
    p.add_argument("--state", choices=("planar", "6dof"), default=None, help="filter state (default planar)")
    p.add_argument("--particles", type=validate.PARTICLES, default=None,
                   help="number of particles when tracking (default 200)")
    add_particle_bounds_arguments(p)
    p.add_argument(
        "--points", type=validate.POINTS, default=None, help="points of each frame per iteration (default 300)"
    )
    p.add_argument("--seed", type=validate.SEED, default=None, help="filter seed (default 0)")
    p.add_argument("--resampling", choices=RESAMPLING_NAMES, default=None, help="resampling scheme (default systematic; paper: the paper's keep-the-best-half)")
    p.add_argument(
        "--config", type=validate.path_arg, default=None,
        help="configuration, YAML or JSON (schema: a summary.json's 'config': the filter, index, strategy, "
             "threads, max_depth); a run's summary.json also replays its inputs (odometry, ground truth and "
             "its frame, depth scale, intrinsics, mount, up axis, start) where no flag is given",
    )
    p.add_argument("--motion", default=None, help="MotionNoise fields, e.g. 'trans_per_m=0.2,rot_per_m=0.3'")
    p.add_argument("--sensor", default=None, help="SensorModel fields, e.g. 'map_sigma=0.01,radius=0.05'")
    p.add_argument("--no-color", action="store_true", help="geometry-only likelihood (maps without colour)")
    p.add_argument("--max-depth", type=validate.number(MIN_DEPTH_LIMIT_M, MAX_DEPTH_LIMIT_M), default=None,
                   help="ignore depth readings beyond this (m)")
    add_dataset_arguments(p)
    add_frame_arguments(p, replayable=True)
    add_execution_arguments(p, replayable=True)
    outputs.add_output_arguments(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar (none either when stderr is "
                   "not a terminal)")
    p.set_defaults(run=run_localize)
