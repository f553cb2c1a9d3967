"""``rgbd-mcl map build``: build a coloured point map from a dataset (or the simulated apartment);
``rgbd-mcl map convert``: another format, optionally voxel-downsampled (a scanner's LAS/LAZ to the filter's
resolution)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from rgbd_mcl._files import creating
from rgbd_mcl.cli import validate
from rgbd_mcl.cli.inputs import add_frame_arguments
from rgbd_mcl.cli.options import add_dataset_arguments
from rgbd_mcl.errors import ConfigError


def check_map_output(path: Path) -> None:
    """A new file whose suffix names a format write_map knows, before anything is read or built."""
    from rgbd_mcl.map.io import MAP_FORMATS, MAP_SUFFIXES

    validate.output_file(path, "--output")
    if path.suffix.lower() not in MAP_FORMATS:
        raise ConfigError(f"--output {path}: expected a map file ending in {MAP_SUFFIXES}")


def origin_option(text: str) -> tuple[float, float, float]:
    """--origin: three finite numbers, comma- or space-separated."""
    from rgbd_mcl._validate import decimals

    try:
        values = decimals(text)
    except ValueError:
        values = []
    if len(values) != 3 or not all(abs(v) < 1e9 for v in values):
        raise argparse.ArgumentTypeError(f"expected three finite numbers x,y,z in metres, got {text!r}")
    return values[0], values[1], values[2]


def run_build(args: argparse.Namespace) -> int:
    import numpy as np

    from rgbd_mcl.map.io import write_map

    start = time.perf_counter()
    check_map_output(args.output)
    if args.sim and args.dataset is not None:
        raise ConfigError(f"map build: {args.dataset} and --sim: expected a DATASET or --sim (the simulated "
                          "apartment), not both")
    if args.sim:
        import sys

        if args.voxel < validate.SIM_VOXEL_MIN:
            raise ConfigError(f"--voxel {args.voxel}: the simulated apartment's map needs voxels of "
                              f"{validate.SIM_VOXEL_MIN} m at least (it is rendered at 160x120)")

        from rgbd_mcl.sim.mapping import MapConfig, apartment_map_cached

        cached = apartment_map_cached(MapConfig(voxel=args.voxel, seed=args.seed), args.cache_dir,
                                      not args.no_cache, progress=not args.quiet and sys.stderr.isatty())
        point_map = cached.point_map
        source = "the simulated apartment (" + ("cache" if cached.from_cache else "mapping route") + ")"
    elif args.dataset is not None:
        from rgbd_mcl.cli.options import open_dataset_from_args
        from rgbd_mcl.pipeline.checks import groundtruth_rows
        from rgbd_mcl.pipeline.localize import build_map_from_dataset

        dataset = open_dataset_from_args(args)
        if args.base_to_camera is None and np.allclose(dataset.T_base_camera, np.eye(4)):
            print("map: no --base-to-camera given: the camera is the base (T_base_camera = identity)")
        point_map = build_map_from_dataset(dataset, voxel=args.voxel, stride=args.stride)
        gt = groundtruth_rows(dataset)  # the frames the map used: those with a ground-truth pose
        posed = len(dataset) if gt is None else int(np.isfinite(gt).all(axis=(1, 2)).sum())
        others = f" (of {len(dataset)}: the others have no ground truth)" if posed < len(dataset) else ""
        source = f"{posed} frame{'' if posed == 1 else 's'} of {args.dataset}{others}"
    else:
        raise ConfigError("map build: expected a DATASET or --sim (the simulated apartment)")
    with creating(args.output) as tmp:
        write_map(tmp, point_map)
    print(f"map: {len(point_map):,} points at {args.voxel} m from {source} "
          f"in {time.perf_counter() - start:.1f} s -> {args.output}")
    return 0


def run_convert(args: argparse.Namespace) -> int:
    from rgbd_mcl.map.io import read_map, write_map

    start = time.perf_counter()
    validate.input_file(args.input, "INPUT", "map file")
    check_map_output(args.output)
    point_map = read_map(args.input, allow_no_color=args.allow_no_color, drop_non_finite=True, origin=args.origin)
    read = len(point_map)
    if args.voxel is not None:
        point_map = point_map.voxel_downsample(args.voxel)
    if len(point_map) == 0:
        raise ConfigError(f"{args.input}: no finite points to write")
    with creating(args.output) as tmp:
        write_map(tmp, point_map)
    kept = f", {len(point_map):,} after {args.voxel} m voxels" if args.voxel is not None else ""
    shift = "" if args.origin is None else f", {' '.join(f'{v:g}' for v in args.origin)} m subtracted"
    print(f"map: {read:,} points{kept}{shift} in {time.perf_counter() - start:.1f} s -> {args.output}")
    if args.origin is not None:
        print("map: subtract the same origin from poses given in the survey frame (ground truth, --init)")
    return 0


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("map", help="build and convert coloured point maps")
    sub = parser.add_subparsers(dest="map_command", required=True)
    build = sub.add_parser("build", help="build a map from RGBD frames with poses; writes PLY, PCD or NPZ")
    build.add_argument("dataset", nargs="?", default=None, help="dataset folder or bag (TUM RGB-D, ROS bag)")
    build.add_argument("--sim", action="store_true", help="map the simulated apartment along its mapping route")
    build.add_argument("-o", "--output", required=True, type=validate.new_file_arg, help="map file to write (.ply, .pcd, .npz, .las, .laz)")
    build.add_argument("--voxel", type=validate.VOXEL, default=0.02, help="voxel edge in metres (default 0.02)")
    build.add_argument("--stride", type=validate.whole(1, 64), default=2, help="use every n-th pixel of each frame (default 2)")
    build.add_argument("--seed", type=validate.SEED, default=0, help="apartment and sensor-noise seed (--sim)")
    build.add_argument("--cache-dir", type=validate.path_arg, default=None,
                       help="map cache folder (default $RGBD_MCL_CACHE or ~/.cache/rgbd-mcl)")
    build.add_argument("--no-cache", action="store_true", help="rebuild without reading or writing the cache")
    build.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_dataset_arguments(build)
    add_frame_arguments(build, up=False)
    build.set_defaults(run=run_build)

    convert = sub.add_parser("convert", help="write a map in another format (.ply, .pcd, .npz, .las, .laz), "
                             "optionally voxel-downsampled")
    convert.add_argument("input", type=validate.path_arg, help="map file (.ply, .pcd, .npz, .las, .laz)")
    convert.add_argument("-o", "--output", required=True, type=validate.new_file_arg, help="map file to write; its suffix picks the format")
    convert.add_argument("--voxel", type=validate.VOXEL, default=None,
                         help="keep one point per voxel of this edge in metres, position and colour averaged "
                              "(e.g. 0.02, the filter's resolution; default: every point)")
    convert.add_argument("--origin", type=origin_option, default=None, metavar="X,Y,Z",
                         help="metres subtracted from every point before it is stored as float32 (a scan in its "
                              "survey frame, e.g. UTM, keeps its millimetres near the origin)")
    convert.add_argument("--allow-no-color", action="store_true",
                         help="read a colourless map with a uniform grey instead of refusing it")
    convert.set_defaults(run=run_convert)
