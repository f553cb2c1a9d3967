"""The frame options of commands that read a user's recording, and the record of every input a run used.

REP-103/105 frames: odometry is T_odom_base, ``--init`` T_map_base, the camera is mounted by
T_base_camera (``--base-to-camera``; a ROS bag's /tf_static when absent; else the camera is the base), and
ground truth is of the camera (TUM's convention, the default for TUM folders) or of the base
(``--groundtruth-frame``). Standard library only at import time: ``--help`` must not load numba or scipy.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rgbd_mcl._limits import DEPTH_SCALE_RANGE, is_depth_scale
from rgbd_mcl.errors import ConfigError

UP_AXES = ("x", "y", "z", "-x", "-y", "-z")  # rgbd_mcl.frames.UP_AXES; a test keeps them equal
DATASET_KINDS = ("tum", "rosbag", "sim")  # rgbd_mcl.datasets.DATASET_KINDS; a test keeps them equal
#: rgbd_mcl.datasets.tum.INTRINSICS_PRESETS and INTRINSICS_FILES (a test keeps them equal).
INTRINSICS_PRESETS = ("tum-default", "tum-fr1", "tum-fr2", "tum-fr3", "xtion")
INTRINSICS_FILES = ("camera-intrinsics.txt", "intrinsics.txt", "camera.txt")
INTRINSICS_HELP = (f"camera intrinsics: a preset ({', '.join(INTRINSICS_PRESETS)}) or a text file holding a 3x3 "
                   "matrix [[fx 0 cx] [0 fy cy] [0 0 1]] or one line 'fx fy cx cy [width height]' (pixels). "
                   f"Default: {', '.join(INTRINSICS_FILES)} in the dataset folder or its parent")
TRANSFORM_HELP = ("T_base_camera, the camera's mount on the robot base (base_link -> camera optical frame): "
                  "7 numbers 'x y z qx qy qz qw' (metres, unit quaternion xyzw), or a file holding one "
                  "such line or a 4x4 matrix ('#' comment lines allowed). Default: a ROS bag's /tf_static, "
                  "else none (the camera is the base)")


def add_frame_arguments(p: argparse.ArgumentParser, *, up: bool = True, replayable: bool = False) -> None:
    """--base-to-camera, --groundtruth-frame and (``up``) --up; their defaults stay None, so a replayed
    summary (``replayable``, see replay_inputs) can tell a flag given from one left out."""
    del replayable  # every frame flag defaults to None already
    p.add_argument("--base-to-camera", default=None, metavar="'x y z qx qy qz qw'|FILE", help=TRANSFORM_HELP)
    p.add_argument("--groundtruth-frame", choices=("camera", "base"), default=None,
                   help="what the ground truth holds: T_world_camera (TUM's convention; default for TUM "
                        "folders) or T_world_base (default for ROS bags and the simulator)")
    if up:
        p.add_argument("--up", choices=UP_AXES, default=None,
                       help="the map's up axis (default z; SUN3D and many SLAM maps are y-up): the planar "
                            "state and --global work on the floor across it; outputs stay in the map's frame")


def base_to_camera(args: argparse.Namespace) -> Any:
    """T_base_camera (4, 4) from --base-to-camera, or None when it is not given."""
    if args.base_to_camera is None:
        return None
    from rgbd_mcl.datasets.base import checked_mount
    from rgbd_mcl.frames import transform_from_text

    return checked_mount(transform_from_text(args.base_to_camera), "--base-to-camera")


def resolve_groundtruth(args: argparse.Namespace) -> Path | None:
    """--groundtruth as given when it exists (from the working directory), else inside the dataset folder;
    the error names both places."""
    given = args.groundtruth
    if given is None:
        return None
    given = Path(given)
    if given.is_file():
        return given
    folder = Path(args.dataset)
    inside = folder / given
    if folder.is_dir() and inside.is_file():
        return inside
    raise ConfigError(f"--groundtruth: no such file {given} (from the working directory {Path.cwd()}) nor "
                      f"{inside} (in the dataset folder); expected a TUM trajectory 'timestamp tx ty tz qx qy qz qw'")


def frame_options(args: argparse.Namespace, kind: str) -> dict[str, Any]:
    """The loader options the frame flags give a dataset of ``kind``."""
    options: dict[str, Any] = {}
    T = base_to_camera(args)
    if T is not None:
        if kind == "sim":
            raise ConfigError("--base-to-camera: the simulated apartment has its own mount; "
                              "use `rgbd-mcl sim export` to record it as a user's robot would")
        options["T_base_camera"] = T
    frame = getattr(args, "groundtruth_frame", None)
    if frame is not None and kind == "tum":
        options["groundtruth_frame"] = frame
    elif frame == "camera":
        raise ConfigError(f"--groundtruth-frame camera: a {kind} dataset's ground truth is of the base")
    return options


def evaluated_frame(args: argparse.Namespace, kind: str) -> str:
    """The frame the run is scored in: the one the ground truth is given in."""
    frame = getattr(args, "groundtruth_frame", None)
    return frame if frame is not None else ("camera" if kind == "tum" else "base")


def mount_source(args: argparse.Namespace, kind: str, T_base_camera: Any) -> str:
    """Where T_base_camera came from: "--base-to-camera", "/tf_static", or "none (the camera is the base)"."""
    import numpy as np

    if args.base_to_camera is not None:
        return "--base-to-camera"
    if kind == "rosbag" and not np.allclose(T_base_camera, np.eye(4)):
        return "/tf_static"
    return "none (the camera is the base)"


def recorded_path(value: Any) -> str | None:
    """A file or folder input as summary.json records it: absolute when it exists, so that ``--config
    SUMMARY`` replays it from any working folder (a run's relative ``w0/odometry.txt`` named another file,
    or none, elsewhere); anything else (an inline mount, "the rosbag dataset's own") as given."""
    if value is None:
        return None
    path = Path(str(value))
    return str(path.resolve()) if path.exists() else str(value)


def inputs_record(args: argparse.Namespace, dataset: Any, kind: str) -> dict[str, Any]:
    """Every input of a run, for its summary.json: files, depth scale, intrinsics, mount, up axis, frames."""
    import numpy as np

    groundtruth = None
    if args.groundtruth is not None:
        groundtruth = recorded_path(resolve_groundtruth(args))
    elif kind == "tum" and (Path(args.dataset) / "groundtruth.txt").is_file():
        groundtruth = recorded_path(Path(args.dataset) / "groundtruth.txt")  # the loader's default
    elif kind != "tum" and dataset.groundtruth() is not None:
        groundtruth = f"the {kind} dataset's own"
    return {
        "dataset": recorded_path(args.dataset),
        "kind": kind,
        "map": recorded_path(args.map),
        "odometry": recorded_path(args.odometry),
        "groundtruth": groundtruth,
        "groundtruth_frame": evaluated_frame(args, kind),
        "depth_scale": getattr(dataset, "depth_scale", None),
        "intrinsics": dataset.intrinsics._asdict(),
        "intrinsics_given": args.intrinsics,
        "base_to_camera": recorded_path(args.base_to_camera),
        "T_base_camera": np.round(dataset.T_base_camera, 9).tolist(),
        "mount": mount_source(args, kind, dataset.T_base_camera),
        "up": getattr(args, "up", "z"),
        **{REPLAYED[dest]: getattr(args, dest, None) for dest in RECORDED_OPTIONS},
    }


#: Flag (argparse dest) -> the key of summary.json's "inputs" that replays it: every input that changes
#: the trajectory; the options of the localizer itself (filter, index, depth limit) are its "config".
REPLAYED = {"odometry": "odometry", "groundtruth": "groundtruth", "groundtruth_frame": "groundtruth_frame",
            "depth_scale": "depth_scale", "intrinsics": "intrinsics_given", "base_to_camera": "base_to_camera",
            "up": "up", "init": "init", "init_sigma": "init_sigma", "kind": "kind", "depth_topic": "depth_topic",
            "rgb_topic": "rgb_topic", "camera_info_topic": "camera_info_topic", "odom_topic": "odometry_topic"}


#: The REPLAYED flags that inputs_record copies as they were given (the others it resolves: files, the mount).
RECORDED_OPTIONS = ("init_sigma", "depth_topic", "rgb_topic", "camera_info_topic", "odom_topic")


def replayed_value(key: str, value: Any, where: str) -> Any:
    """``value`` of summary.json's ``inputs.key`` if it is what the flag it replays takes, else a ConfigError
    naming the key: a summary is a file like any other, and may have been edited."""
    if key == "depth_scale":
        ok, expected = is_depth_scale(value), DEPTH_SCALE_RANGE
    elif key == "kind":
        ok, expected = value in DATASET_KINDS, f"one of {', '.join(DATASET_KINDS)}"
    elif key == "groundtruth_frame":
        ok, expected = value in ("camera", "base"), "'camera' or 'base'"
    elif key == "up":
        ok, expected = value in UP_AXES, f"one of {', '.join(UP_AXES)}"
    elif key == "global":
        ok, expected = isinstance(value, bool), "true or false"
    else:  # file names and transforms, as text
        ok, expected = isinstance(value, str) and 0 < len(value) <= 4096 and "\x00" not in value, "text"
    if not ok:
        raise ConfigError(f"{where}: inputs.{key}: expected {expected}, got {value!r:.80}")
    return value


def replay_inputs(args: argparse.Namespace) -> list[str]:
    """Fill the flags left out from the "inputs" of the summary.json given as --config, and say which
    were replayed and which were not; returns the replayed flag names."""
    from rgbd_mcl.pipeline.config import load_config_document

    if args.config is None:
        return []
    inputs = load_config_document(args.config).get("inputs")
    where = f"--config {args.config}"
    if inputs is None:
        return []
    if not isinstance(inputs, dict):
        raise ConfigError(f"{where}: inputs: expected a mapping of the run's inputs, got {type(inputs).__name__}")
    replayed = []
    for dest, key in REPLAYED.items():
        value = inputs.get(key)
        if value is None or getattr(args, dest, None) is not None:
            continue
        value = replayed_value(key, value, where)
        if dest == "groundtruth" and not Path(str(value)).is_file():
            continue  # "the rosbag dataset's own" and the like name no file
        if dest in ("init", "init_sigma") and args.global_start:
            continue
        if dest in ("odometry", "groundtruth"):
            value = Path(value)
        setattr(args, dest, value)
        replayed.append("--" + dest.replace("_", "-"))
    if replayed_value("global", inputs.get("global", False), where) and args.init is None and not args.global_start:
        args.global_start = True
        replayed.append("--global")
    not_replayed = ["DATASET", "--map", "--out"]
    print(f"localize: --config {args.config} replays {', '.join(replayed) or 'no input'}; not replayed: "
          f"{', '.join(not_replayed)} (given on this command line)")
    if str(inputs.get("dataset")) != recorded_path(args.dataset):
        print(f"localize: note: that run read {inputs.get('dataset')}, this one reads {args.dataset}")
    return replayed
