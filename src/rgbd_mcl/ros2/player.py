"""Publish a recording through rclpy as a robot would: ``rgbd-mcl ros2 play``.

Any dataset rgbd-mcl reads (a TUM folder, a ``sim export`` recording, a ROS 1/2 bag) becomes, per frame:
depth (``32FC1`` metres, so the node sees exactly the floats an offline run reads; ``16UC1`` millimetres
on request), colour (``rgb8``), ``CameraInfo``, ``odom -> base_link`` on ``/tf`` and ``/clock``;
``base_link -> camera`` once on the latched ``/tf_static``. Frames follow the recording's own timestamps,
scaled by ``rate`` (or a fixed ``hz``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rgbd_mcl import rosmsg
from rgbd_mcl._types import F64
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.ros2.interfaces import RclpyTypes, message_class
from rgbd_mcl.ros2.params import NodeParams

TYPES = RclpyTypes()


@dataclass(frozen=True)
class PlayTopics:
    """Where the player publishes: by default where the node (NodeParams) listens."""

    depth: str = NodeParams.depth_topic
    rgb: str = NodeParams.rgb_topic
    camera_info: str = NodeParams.camera_info_topic
    camera_frame: str = "camera_color_optical_frame"
    odom_frame: str = NodeParams.odom_frame_id
    base_frame: str = NodeParams.base_frame_id


#: How long ``play(reliable=True)`` waits for its publishers to be matched before sending anyway.
MATCH_TIMEOUT_S = 10.0


def wait_for_subscribers(publishers: Sequence[Any], timeout_s: float = MATCH_TIMEOUT_S) -> bool:
    """Whether every publisher has a subscriber within ``timeout_s`` (DDS discovery runs on its own threads,
    no spinning needed): a frame published earlier reaches no one, so a subscriber that must get every
    frame (the interop test's, comparing every pose with an offline run) saw its first ones dropped when
    discovery was slow."""
    deadline = time.monotonic() + timeout_s
    while not all(pub.get_subscription_count() > 0 for pub in publishers):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def play(
    dataset: Any, T_odom: F64, node: Any, *, rate: float = 1.0, hz: float | None = None,
    topics: PlayTopics = PlayTopics(), frames: int | None = None,
    on_frame: Callable[[int], Any] | None = None, stop: Callable[[], bool] = lambda: False,
    reliable: bool = False, depth_mm: bool = False, loops: int = 1, now: bool = False,
) -> int:
    """Publish ``dataset``'s frames with odometry ``T_odom`` (n, 4, 4) from the rclpy ``node``; returns
    the frames published. ``reliable`` makes sure a reliable subscriber gets every image (tests);
    ``depth_mm`` sends 16UC1 millimetres; ``loops`` plays the recording that many times, each later than
    the last (throughput benchmarks); ``now`` stamps each frame and its odometry with the wall clock when it
    is sent, as a live camera stamps its captures (latency measured from the stamp)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    if not (rate > 0 and np.isfinite(rate)) or (hz is not None and not (hz > 0 and np.isfinite(hz))):
        raise ConfigError(f"rate: expected a positive speed-up (and --hz a positive rate), got {rate}, {hz}")
    images = QoSProfile(depth=30, reliability=ReliabilityPolicy.RELIABLE) if reliable else qos_profile_sensor_data
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    image = message_class(rosmsg.IMAGE)
    depth_pub = node.create_publisher(image, topics.depth, images)
    rgb_pub = node.create_publisher(image, topics.rgb, images)
    info_pub = node.create_publisher(message_class(rosmsg.CAMERA_INFO), topics.camera_info, qos_profile_sensor_data)
    tf_pub = node.create_publisher(message_class(rosmsg.TF_MESSAGE), "/tf", 100)
    clock_pub = node.create_publisher(message_class("rosgraph_msgs/msg/Clock"), "/clock", 10)
    static_pub = node.create_publisher(message_class(rosmsg.TF_MESSAGE), "/tf_static", latched)
    static_pub.publish(rosmsg.tf_message(
        [(0.0, topics.base_frame, topics.camera_frame, np.asarray(dataset.T_base_camera))], TYPES))
    if reliable:  # a message sent before discovery matched a subscriber is lost to it, reliable or not
        wait_for_subscribers((depth_pub, rgb_pub, info_pub, tf_pub))
    clock = message_class("rosgraph_msgs/msg/Clock")
    timestamps = np.asarray(dataset.timestamps(), np.float64)
    step = float(np.median(np.diff(timestamps))) if len(timestamps) > 1 else 1.0
    span = float(timestamps[-1] - timestamps[0]) + step if len(timestamps) else 0.0
    start, t0, sent = time.perf_counter(), float(timestamps[0]) if len(timestamps) else 0.0, 0
    for loop in range(loops):
        for i, frame in enumerate(dataset.frames()):
            if (frames is not None and i >= frames) or stop():
                break
            k = loop * len(timestamps) + i
            t = float(timestamps[i]) + loop * span
            wait = start + (k / hz if hz else (t - t0) / rate) - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            if now:
                t = time.time()
            depth = np.asarray(frame.depth, np.float32)
            if depth_mm:
                depth = np.round(depth * 1000.0).astype(np.uint16)
            clock_pub.publish(clock(clock=rosmsg.stamp_message(t, TYPES)))
            # odometry first: the node waits for the odometry that covers a frame's stamp
            tf_pub.publish(rosmsg.tf_message([(t, topics.odom_frame, topics.base_frame, T_odom[i])], TYPES))
            info_pub.publish(rosmsg.camera_info_message(t, topics.camera_frame, dataset.intrinsics, TYPES))
            depth_pub.publish(rosmsg.image_message(t, topics.camera_frame, depth, TYPES))
            rgb_pub.publish(rosmsg.image_message(t, topics.camera_frame, np.asarray(frame.rgb, np.uint8), TYPES))
            sent += 1
            if on_frame is not None:
                on_frame(k)
    return sent
