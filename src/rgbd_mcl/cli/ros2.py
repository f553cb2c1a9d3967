"""``rgbd-mcl ros2``: the localizer as a ROS 2 node over DDS (no ROS installation needed), and
``rgbd-mcl ros2 play``: a recording published as a robot would (extra ``rgbd-mcl[ros2]``)."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

from rgbd_mcl.cli.inputs import add_frame_arguments
from rgbd_mcl.cli.options import add_dataset_arguments, open_dataset_from_args
from rgbd_mcl.errors import ConfigError


def _loopback(args: argparse.Namespace) -> None:
    if args.loopback and not os.environ.get("CYCLONEDDS_URI"):
        from rgbd_mcl.ros2.dds import loopback_config

        os.environ["CYCLONEDDS_URI"] = loopback_config()  # read by Cyclone when the participant starts


def run_node(args: argparse.Namespace) -> int:
    from rgbd_mcl.ros2.node import LocalizerNode
    from rgbd_mcl.ros2.params import read_params

    _loopback(args)
    overrides = {"map": None if args.map is None else str(args.map), "initial_pose": args.init,
                 "global_localization": True if args.global_start else None}
    params = read_params(args.params, **overrides)
    node = LocalizerNode(params)
    start = time.perf_counter()
    node.start()
    print(f"ros2: node {params.depth_topic} + {params.rgb_topic} -> /amcl_pose, /particle_cloud, /tf "
          f"(domain {node.bus.domain}); Ctrl-C stops", flush=True)
    try:
        while args.duration is None or time.perf_counter() - start < args.duration:
            if node.error is not None:
                raise node.error
            time.sleep(0.05)
    finally:
        node.stop()
        summary = node.summary()
        if args.stats is not None:
            args.stats.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        print("ros2: " + ", ".join(f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}"
                                   for k, v in summary.items()), flush=True)
    return 0


def run_play(args: argparse.Namespace) -> int:
    import numpy as np

    from rgbd_mcl.ros2.dds import Bus
    from rgbd_mcl.ros2.player import play
    from rgbd_mcl.trajectory import read_tum

    _loopback(args)
    dataset = open_dataset_from_args(args)
    if args.odometry is not None:
        from rgbd_mcl.pipeline.checks import odometry_at_frames

        T_odom = odometry_at_frames(read_tum(args.odometry), np.asarray(dataset.timestamps(), np.float64))
    else:
        own = dataset.odometry()
        if own is None:
            raise ConfigError(f"{args.dataset}: no odometry in the recording; give --odometry FILE (TUM)")
        T_odom = np.asarray(own, np.float64)
    with Bus() as bus:
        time.sleep(args.discovery_wait)  # let subscribers discover the writers before the first frame
        sent = play(dataset, T_odom, bus, rate=args.rate, hz=args.hz, frames=args.frames,
                    image_qos="reliable" if args.reliable else "sensor_data", loops=args.loops)
        time.sleep(0.5)  # reliable samples still in flight
    print(f"ros2 play: {sent} frames of {dataset.name} published", flush=True)
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("ros2", help="the localizer as a ROS 2 node over DDS; 'ros2 play' publishes a recording")
    p.add_argument("--map", type=Path, default=None, help="coloured point map (.ply, .pcd, .npz) in the map frame")
    p.add_argument("--params", type=Path, default=None,
                   help="ROS 2 params file ('rgbd_mcl: ros__parameters: ...'; names as localize's options)")
    p.add_argument("--init", default=None, metavar="'x y z qx qy qz qw'", help="start pose T_map_base")
    p.add_argument("--global", dest="global_start", action="store_true", help="start with global localization")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds (default: Ctrl-C)")
    p.add_argument("--stats", type=Path, default=None, help="write frame counts and latencies (JSON) on exit")
    p.add_argument("--loopback", action="store_true",
                   help="keep DDS on 127.0.0.1 (unless CYCLONEDDS_URI is set): trying it on one machine")
    p.set_defaults(run=run_node)
    sub = p.add_subparsers(dest="ros2_command")
    play = sub.add_parser("play", help="publish a TUM folder, sim export or ROS bag onto DDS as a robot would")
    play.add_argument("dataset", help="TUM folder, ROS 1 .bag or ROS 2 bag folder")
    play.add_argument("--odometry", type=Path, default=None, help="TUM file of T_odom_base (default: the recording's)")
    play.add_argument("--rate", type=float, default=1.0, help="speed-up over the recording's own time (default 1)")
    play.add_argument("--hz", type=float, default=None, help="a fixed frame rate instead of the recording's times")
    play.add_argument("--frames", type=int, default=None, help="the first frames only")
    play.add_argument("--loops", type=int, default=1, help="play the recording this many times (default 1)")
    play.add_argument("--reliable", action="store_true",
                      help="publish images reliably (default: best effort, as ROS 2 sensor data)")
    play.add_argument("--discovery-wait", type=float, default=1.0, help="seconds to wait before the first frame")
    play.add_argument("--loopback", action="store_true", help="keep DDS on 127.0.0.1 (unless CYCLONEDDS_URI is set)")
    add_dataset_arguments(play)
    add_frame_arguments(play, up=False)
    play.set_defaults(run=run_play)
