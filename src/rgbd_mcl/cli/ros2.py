"""``rgbd-mcl ros2``: the localizer as a ROS 2 lifecycle node on rclpy (a sourced ROS 2 install or the
``ros2`` extra's wheels), and ``rgbd-mcl ros2 play``: a recording published through rclpy as a robot would.

Both take ``--ros-args ...`` last, as every ROS 2 executable does (``--params-file FILE``, ``-r
__node:=NAME``, ``-p name:=value``)."""

from __future__ import annotations

import argparse
import itertools
import re
import time
from pathlib import Path
from typing import Any

from rgbd_mcl.cli import validate
from rgbd_mcl.cli.inputs import add_frame_arguments
from rgbd_mcl.cli.options import add_dataset_arguments, open_dataset_from_args
from rgbd_mcl.errors import ConfigError


def _init_rclpy(args: argparse.Namespace, extra: list[str]) -> Any:
    """rclpy initialised with the command's ROS arguments (``--params`` is ``--params-file``)."""
    from rgbd_mcl.ros2.interfaces import require_rclpy

    rclpy = require_rclpy()
    from rgbd_mcl.pipeline.config import load_config_document

    ros_args = list(args.ros_args or [])
    files = [("--params-file", path) for flag, path in itertools.pairwise(ros_args)
             if flag == "--params-file"]
    params = getattr(args, "params", None)
    if params is not None:
        if not Path(params).is_file():
            kind = "not a regular file (a folder, FIFO or device)" if Path(params).exists() else "no such file"
            raise ConfigError(f"--params {params}: {kind}; expected a ROS 2 params file")
        files.append(("--params", str(params)))
        ros_args += ["--params-file", str(params)]
    # each read first as any config file is (size, nesting, each key once, a mapping), so that rcl sees
    # only sane YAML: rcl's own parser keeps the last of a key given twice
    for option, path in files:
        load_config_document(path, option, yaml_only=True)
    ros_args += extra
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.signals import SignalHandlerOptions

    # Ctrl-C and SIGTERM stay the command's (exit 130, the node shut down in order), not rclpy's
    try:
        rclpy.init(args=["rgbd-mcl", "--ros-args", *ros_args] if ros_args else ["rgbd-mcl"],
                   signal_handler_options=SignalHandlerOptions.NO)
    except rclpy_implementation.UnknownROSArgsError as error:  # not an RCLError: a RuntimeError beside it
        raise ConfigError(f"--ros-args: rcl does not know {error}; "
                          "expected ROS 2 arguments (--params-file FILE, -r FROM:=TO, -p NAME:=VALUE, "
                          "--log-level LEVEL)") from error
    except rclpy_implementation.RCLError as error:
        # rcl's own message, without the C source locations it appends
        said = re.sub(r",? at \S+:\d+", "", " ".join(str(error).split()))
        raise ConfigError(f"--ros-args {' '.join(ros_args)}: rcl refused them: {said}") from error
    return rclpy


def _overrides(args: argparse.Namespace) -> list[str]:
    """``-p`` arguments for the command's own options (they win over a params file)."""
    out: list[str] = []
    if args.map is not None:
        out += ["-p", f"map:={args.map}"]
    if args.init is not None:
        from scipy.spatial.transform import Rotation

        from rgbd_mcl.frames import pose_from_text

        T = pose_from_text(args.init, "--init")
        roll, pitch, yaw = Rotation.from_matrix(T[:3, :3]).as_euler("xyz")
        values = {"x": T[0, 3], "y": T[1, 3], "z": T[2, 3], "roll": roll, "pitch": pitch, "yaw": yaw}
        out += ["-p", "set_initial_pose:=true"] + [a for k, v in values.items() for a in ("-p", f"initial_pose.{k}:={float(v)!r}")]
    if args.global_start:
        out += ["-p", "global_localization:=true"]
    return out


def _executor() -> Any:
    """rclpy's events executor where it has one (Kilted and later: callbacks dispatched from C++, so a
    30 Hz pair of VGA images and its /tf keep up), else the single-threaded executor."""
    try:
        from rclpy.experimental.events_executor import EventsExecutor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
    return EventsExecutor()


def run_node(args: argparse.Namespace) -> int:
    from rgbd_mcl.frames import pose_from_text

    if args.init is not None:
        pose_from_text(args.init, "--init")  # a bad pose is refused before rclpy starts
    validate.output_file(args.stats, "--stats")  # and an output that would overwrite a file, or fail on exit
    rclpy = _init_rclpy(args, _overrides(args))
    from rgbd_mcl.ros2.node import LocalizerNode

    node = LocalizerNode()
    executor = _executor()
    executor.add_node(node)
    started = False
    try:
        if node.params.autostart:
            node.trigger_configure()
            if node.configure_error is not None:
                raise node.configure_error  # a bad map or parameter: the command's one-line error, exit 2
            if not node.configured:  # configure raised what no check foresaw: never spin on unconfigured
                raise RuntimeError("the node did not configure; its log above says why")
            node.trigger_activate()
        print(f"ros2: node {node.get_fully_qualified_name()} {node.params.depth_topic} + {node.params.rgb_topic} "
              f"-> amcl_pose, particle_cloud, /tf; Ctrl-C stops", flush=True)
        started, start = True, time.perf_counter()
        while args.duration is None or time.perf_counter() - start < args.duration:
            executor.spin_once(timeout_sec=0.05)
            if node.error is not None:
                raise node.error
    finally:
        summary = node.summary()
        if node.configured:
            node.trigger_shutdown()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        if started:
            if args.stats is not None:
                from rgbd_mcl._files import creating
                from rgbd_mcl.pipeline.results import write_json

                with creating(args.stats) as tmp:
                    write_json(tmp, summary)
            print("ros2: " + ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}"
                                       for k, v in summary.items()), flush=True)
    return 0


def run_play(args: argparse.Namespace) -> int:
    import numpy as np

    from rgbd_mcl.trajectory import read_tum

    dataset = open_dataset_from_args(args)
    if args.odometry is not None:
        from rgbd_mcl.pipeline.checks import odometry_at_frames

        T_odom = odometry_at_frames(read_tum(args.odometry), np.asarray(dataset.timestamps(), np.float64))
    else:
        own = dataset.odometry()
        if own is None:
            raise ConfigError(f"{args.dataset}: no odometry in the recording (no odometry.txt or odometry topic); "
                              "give --odometry FILE (TUM)")
        T_odom = np.asarray(own, np.float64)
    rclpy = _init_rclpy(args, [])
    from rgbd_mcl.ros2.player import play

    node = rclpy.create_node("rgbd_mcl_player")
    try:
        time.sleep(args.discovery_wait)  # let subscribers discover the publishers before the first frame
        sent = play(dataset, T_odom, node, rate=args.rate, hz=args.hz, frames=args.frames,
                    reliable=args.reliable, depth_mm=args.depth_mm, loops=args.loops, now=args.now)
        time.sleep(0.5)  # reliable samples still in flight
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"ros2 play: {sent} frames of {dataset.name} published", flush=True)
    return 0


def run_params(args: argparse.Namespace) -> int:
    """A params file for the node that localizes as ``--config`` does (a run's summary.json, calibrate's
    output, any configuration file)."""
    import yaml

    from rgbd_mcl._files import creating
    from rgbd_mcl.pipeline.config import YAML_SUFFIXES, localizer_config_from_file
    from rgbd_mcl.ros2.params import NODE_NAME, parameters_from_config, params_from_values

    validate.input_file(args.config, "config", "configuration file")
    validate.output_file(args.output, "-o")
    source = args.config.resolve()  # the params file names it for the node
    validate.utf8_names(("config", source), ("-o", args.output))
    if args.output.suffix.lower() not in YAML_SUFFIXES:  # a params file is YAML, whatever --params-file reads
        raise ConfigError(f"-o {args.output}: expected a .yaml or .yml name (a params file is YAML)")
    config = localizer_config_from_file(source, "config")
    values, lost = parameters_from_config(config, str(source))
    if params_from_values(values).localizer_config() != config and not lost:  # the way back is the way there
        raise ConfigError(f"{args.config}: its configuration does not map onto the node's parameters")
    text = (f"# rgbd-mcl ros2 params: the node localizing as {source} says;\n"
            f"# rgbd-mcl ros2 --params {args.output}\n")
    with creating(args.output) as tmp:
        tmp.write_text(text + yaml.safe_dump({NODE_NAME: {"ros__parameters": values}}, sort_keys=False),
                       encoding="utf-8")
    for line in lost:
        print(f"ros2 params: not carried: {line}")
    print(f"ros2 params: wrote {args.output} ({len(values)} parameters, the rest from {source})")
    return 0


#: Longest --duration, seconds (11.6 days): past it the value is a typo for "until Ctrl-C" (1e300 ran on
#: like a hang).
MAX_DURATION_S = 1e6


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("ros2", help="the localizer as a ROS 2 node (rclpy); 'ros2 play' publishes a recording")
    p.add_argument("--map", type=validate.path_arg, default=None, help="coloured point map (.ply, .pcd, .npz, .las, .laz) in the map frame")
    p.add_argument("--params", type=validate.path_arg, default=None,
                   help="ROS 2 params file ('rgbd_mcl: ros__parameters: ...'), as --ros-args --params-file")
    p.add_argument("--init", default=None, metavar="'x y z qx qy qz qw'", help="start pose T_map_base")
    p.add_argument("--global", dest="global_start", action="store_true", help="start with global localization")
    p.add_argument("--duration", type=validate.number(0.0, MAX_DURATION_S, open_low=True), default=None,
                   help=f"stop after this many seconds, at most {MAX_DURATION_S:g} (default: run until Ctrl-C)")
    p.add_argument("--stats", type=validate.new_file_arg, default=None, help="write frame counts and latencies (JSON) on exit")
    p.add_argument("--ros-args", nargs=argparse.REMAINDER, default=None,
                   help="ROS 2 arguments, last: --params-file FILE, -r __node:=NAME, -p name:=value")
    p.set_defaults(run=run_node)
    sub = p.add_subparsers(dest="ros2_command")
    play = sub.add_parser("play", help="publish a TUM folder, sim export or ROS bag through rclpy as a robot would")
    play.add_argument("dataset", help="TUM folder, ROS 1 .bag or ROS 2 bag folder")
    play.add_argument("--odometry", type=validate.path_arg, default=None,
                      help="TUM file of T_odom_base (default: the recording's own, e.g. its odometry.txt)")
    pace = play.add_mutually_exclusive_group()
    pace.add_argument("--rate", type=validate.number(1e-3, 1e3), default=1.0, help="speed-up over the recording's own time (default 1)")
    pace.add_argument("--hz", type=validate.RATE, default=None, help="a fixed frame rate instead of the recording's times")
    play.add_argument("--frames", type=validate.POSITIVE, default=None, help="the first frames only")
    play.add_argument("--loops", type=validate.whole(1, 10**6), default=1, help="play the recording this many times (default 1)")
    play.add_argument("--reliable", action="store_true",
                      help="publish images reliably, from when a subscriber is matched (up to 10 s; default: best effort, as ROS 2 sensor data)")
    play.add_argument("--depth-mm", action="store_true", help="depth as 16UC1 millimetres (default 32FC1 metres)")
    play.add_argument("--now", action="store_true",
                      help="stamp frames with the wall clock as they are sent (a live camera; latency benchmarks)")
    play.add_argument("--discovery-wait", type=validate.number(0.0, 600.0), default=1.0, help="seconds to wait before the first frame")
    play.add_argument("--ros-args", nargs=argparse.REMAINDER, default=None, help="ROS 2 arguments, last")
    add_dataset_arguments(play)
    add_frame_arguments(play, up=False)
    play.set_defaults(run=run_play)
    params = sub.add_parser("params", help="a params file for the node that localizes as a --config file "
                                           "(a run's summary.json, calibrate's output) says")
    params.add_argument("config", type=validate.path_arg, help="configuration file (YAML or JSON; a summary.json)")
    params.add_argument("-o", "--output", required=True, type=validate.new_file_arg, help="params file to write (YAML; new)")
    params.set_defaults(run=run_params)
