"""Options and parsers shared by several commands.

Only the standard library and numpy are imported here: building the parser (``rgbd-mcl --help``) must not
load numba kernels, scipy or the datasets. The name lists mirror the registries they stand for
(rgbd_mcl.map.index.INDEX_NAMES, rgbd_mcl.parallel.STRATEGY_NAMES and DEVICE_STRATEGY_NAMES; the dataset
kinds, rgbd_mcl.datasets.DATASET_KINDS, are the frame options' in rgbd_mcl.cli.inputs); a test keeps them equal.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from rgbd_mcl._limits import MAX_DEPTH_SCALE, MIN_DEPTH_SCALE, PARTICLE_LIMIT, max_particles
from rgbd_mcl._validate import decimal, whole_number
from rgbd_mcl.cli.inputs import DATASET_KINDS, INTRINSICS_HELP, frame_options, resolve_groundtruth
from rgbd_mcl.cli.validate import PARTICLES, THREADS, number, path_arg
from rgbd_mcl.errors import ConfigError

INDEX_NAMES = ("grid", "octree", "lookup", "field")
STRATEGY_NAMES = ("serial", "create-join", "pool", "prange")
DEVICE_STRATEGY_NAMES = ("cuda",)
RESAMPLING_NAMES = ("paper", "systematic")
#: RosbagDataset's topic arguments -> what they name (options --depth-topic, ..., --odom-topic).
TOPIC_OPTIONS = {"depth_topic": "depth image", "rgb_topic": "colour image", "camera_info_topic": "CameraInfo",
                 "odometry_topic": "odometry"}


def add_execution_arguments(p: argparse.ArgumentParser, replayable: bool = False) -> None:
    """--index, --strategy and --threads; ``replayable``: they default to None, so that a --config file
    (a replayed summary) can tell them from ones given, and LocalizerConfig's defaults fill the rest."""
    p.add_argument("--index", choices=INDEX_NAMES, default=None if replayable else "grid",
                   help="neighbour-search index (default grid)")
    p.add_argument("--strategy", choices=STRATEGY_NAMES + DEVICE_STRATEGY_NAMES,
                   default=None if replayable else "serial",
                   help="execution strategy (default serial; cuda: the correction on a GPU, the gpu extra)")
    p.add_argument("--threads", type=THREADS, default=None if replayable else 1,
                   help="threads for the strategy (default 1)")


def check_device(strategy: str, index: str) -> None:
    """Fail before any work (or any results folder) when ``--strategy`` needs a GPU that is not there, or
    one that cannot read ``--index``."""
    if strategy in DEVICE_STRATEGY_NAMES:
        from rgbd_mcl.gpu.correction import check_index, require_cuda

        check_index(index)
        require_cuda()


def parse_pose(text: str) -> np.ndarray:
    """--init: T (4, 4) from "x y z qx qy qz qw" (metres, unit quaternion xyzw)."""
    from rgbd_mcl.frames import pose_from_text

    return pose_from_text(text, "--init")


def parse_assignments(text: str, what: str) -> dict[str, Any]:
    """{"a": 1.0, "b": True} from "a=1,b=true" (numbers, true/false or bare words): each key once, at
    least one pair."""
    out: dict[str, Any] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        key, sep, raw = (part.strip() for part in item.partition("="))
        if not sep:
            raise ConfigError(f"{what}: expected key=value pairs separated by commas, got {item!r}")
        if key in out:
            raise ConfigError(f"{what}: {key} given twice in {text!r}")
        if raw.lower() in ("true", "false"):
            out[key] = raw.lower() == "true"
            continue
        try:
            out[key] = whole_number(raw) if raw.lstrip("-").isdigit() else decimal(raw)
        except ValueError:
            out[key] = raw
    if not out:
        raise ConfigError(f"{what}: expected key=value pairs separated by commas, got {text!r}")
    return out


def add_dataset_arguments(p: argparse.ArgumentParser) -> None:
    """The options that say how to read a dataset (shared with other commands that take DATASET)."""
    p.add_argument("--kind", choices=DATASET_KINDS, default=None, help="dataset kind (default: detect)")
    p.add_argument(
        "--depth-scale", type=number(MIN_DEPTH_SCALE, MAX_DEPTH_SCALE), default=None,
        help="depth PNG units per metre (default 5000, TUM's; millimetre PNGs: 1000)"
    )
    p.add_argument("--intrinsics", default=None, help=INTRINSICS_HELP)
    p.add_argument(
        "--groundtruth", type=path_arg, default=None,
        help="TUM trajectory 'timestamp tx ty tz qx qy qz qw' (metres), from the working directory, else "
             "the dataset folder (default: its groundtruth.txt)"
    )
    for name, what in TOPIC_OPTIONS.items():
        p.add_argument(f"--{name.replace('_', '-').replace('odometry', 'odom')}", default=None, metavar="TOPIC",
                       help=f"ROS bag: the {what} topic (default: the usual driver name, else the only one)")


def open_dataset_from_args(args: argparse.Namespace) -> Any:
    """``args.dataset`` opened as add_dataset_arguments's options say."""
    from rgbd_mcl.datasets import detect_kind, open_dataset

    kind = args.kind or detect_kind(args.dataset)
    names = {"depth_scale": args.depth_scale, "intrinsics": args.intrinsics,
             "groundtruth": resolve_groundtruth(args), **frame_options(args, kind)}
    names |= {name: getattr(args, name.replace("odometry", "odom")) for name in TOPIC_OPTIONS}
    given = {k: v for k, v in names.items() if v is not None}
    topics = [k for k in given if k in TOPIC_OPTIONS]
    if topics and kind != "rosbag":
        options = ", ".join("--" + k.replace("_", "-").replace("odometry", "odom") for k in topics)
        raise ConfigError(f"{options}: for ROS bags only; {args.dataset} is a {kind} dataset")
    folder_only = [k for k in given if k in ("depth_scale", "intrinsics", "groundtruth")]
    if folder_only and kind == "rosbag":
        options = ", ".join("--" + k.replace("_", "-") for k in folder_only)
        raise ConfigError(f"{options}: for TUM folders only; {args.dataset} is a rosbag dataset (its CameraInfo and "
                          "depth encoding give the intrinsics and units, its own pose topic the ground truth)")
    return open_dataset(args.dataset, kind, **given)


def show_warning(message: Any, category: Any, *rest: Any, **kw: Any) -> None:
    """One line per warning: its first, which for a library's long one (numba's on an environment
    variable it cannot parse ends in a traceback) says what happened."""
    lines = str(message).strip().splitlines() or [category.__name__]
    print(f"rgbd-mcl: warning: {lines[0]}", file=sys.stderr)


#: KLD sampling's default maximum: where --global starts (rgbd_mcl.mcl.kld).
MAX_PARTICLES = 5000


def add_particle_bounds_arguments(p: argparse.ArgumentParser) -> None:
    """--min-particles and --max-particles (adaptive particle counts by KLD sampling)."""
    p.add_argument("--min-particles", type=PARTICLES, default=None,
                   help="adaptive particle count (KLD sampling) from this many (default: --particles); "
                        "on with --global or when either bound is given")
    p.add_argument("--max-particles", type=PARTICLES, default=None,
                   help=f"... up to this many, where --global starts (default {MAX_PARTICLES})")


def default_max_particles(low: int) -> int:
    """Where a global start's KLD sampling begins: MAX_PARTICLES, or what the memory budget holds, the
    fewer, and never below ``low``."""
    return max(min(MAX_PARTICLES, max_particles()), low)


def particle_bounds(args: argparse.Namespace, particles: int) -> dict[str, int] | None:
    """KLDConfig bounds the options ask for, or None for a fixed count: adaptive with --global or with
    either bound given; the minimum defaults to the tracking count ``particles``, the maximum to
    MAX_PARTICLES or what the memory budget holds, the fewer (a bound given is checked as it is)."""
    if not (args.global_start or args.min_particles is not None or args.max_particles is not None):
        return None
    low = particles if args.min_particles is None else args.min_particles
    high = default_max_particles(low) if args.max_particles is None else args.max_particles
    if not 4 <= low <= high:
        raise ConfigError(f"--min-particles/--max-particles: expected 4 <= min <= max, got {low}, {high}")
    if high > max_particles():
        raise ConfigError(f"--max-particles: expected at most {max_particles():,} ({PARTICLE_LIMIT}), got {high:,}")
    return {"min_particles": low, "max_particles": high}
