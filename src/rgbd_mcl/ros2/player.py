"""Publish a recording onto DDS as a robot would: ``rgbd-mcl ros2 play``.

Any dataset rgbd-mcl reads (a TUM folder, a ``sim export`` recording, a ROS 1/2 bag) becomes, per frame:
depth (``32FC1`` metres, so the node sees exactly the floats an offline run reads), colour (``rgb8``),
``CameraInfo``, ``odom -> base_link`` on ``/tf`` and ``/clock``; ``base_link -> camera`` once on the latched
``/tf_static``. Frames follow the recording's own timestamps, scaled by ``rate`` (or a fixed ``hz``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.ros2 import messages as m
from rgbd_mcl.ros2.dds import Bus
from rgbd_mcl.ros2.params import NodeParams


@dataclass(frozen=True)
class PlayTopics:
    """Where the player publishes: by default where the node (NodeParams) listens."""

    depth: str = NodeParams.depth_topic
    rgb: str = NodeParams.rgb_topic
    camera_info: str = NodeParams.camera_info_topic
    camera_frame: str = "camera_color_optical_frame"
    odom_frame: str = NodeParams.odom_frame_id
    base_frame: str = NodeParams.base_frame_id


def image_message(t: float, frame_id: str, array: np.ndarray) -> Any:
    """sensor_msgs/Image of float32 depth (32FC1) or uint8 RGB (rgb8)."""
    if array.dtype == np.float32 and array.ndim == 2:
        encoding, step = "32FC1", 4 * array.shape[1]
    elif array.dtype == np.uint8 and array.ndim == 3 and array.shape[2] == 3:
        encoding, step = "rgb8", 3 * array.shape[1]
    else:
        raise ConfigError(f"image: expected float32 (h, w) depth or uint8 (h, w, 3) colour, got {array.dtype} "
                          f"{array.shape}")
    return m.make("sensor_msgs/msg/Image", header=m.header(t, frame_id), height=array.shape[0], width=array.shape[1],
                  encoding=encoding, is_bigendian=0, step=step, data=np.ascontiguousarray(array).tobytes())


def camera_info_message(t: float, frame_id: str, k: Any) -> Any:
    K = [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]
    P = [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return m.make("sensor_msgs/msg/CameraInfo", header=m.header(t, frame_id), height=k.height, width=k.width,
                  distortion_model="plumb_bob", d=[0.0] * 5, k=K, r=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], p=P)


def tf_message(t: float, parent: str, child: str, T: F64) -> Any:
    return m.make("tf2_msgs/msg/TFMessage", transforms=[m.make(
        "geometry_msgs/msg/TransformStamped", header=m.header(t, parent), child_frame_id=child,
        transform=m.transform_message(T))])


def play(
    dataset: Any, T_odom: F64, bus: Bus, *, rate: float = 1.0, hz: float | None = None,
    topics: PlayTopics = PlayTopics(), frames: int | None = None,
    on_frame: Callable[[int], Any] | None = None, stop: Callable[[], bool] = lambda: False,
    image_qos: str = "sensor_data", loops: int = 1,
) -> int:
    """Publish ``dataset``'s frames with odometry ``T_odom`` (n, 4, 4); returns the frames published.
    ``image_qos`` "reliable" makes sure a reliable subscriber gets every image (tests); ``loops`` plays the
    recording that many times, each later than the last (throughput benchmarks)."""
    if not (rate > 0 and np.isfinite(rate)) or (hz is not None and not (hz > 0 and np.isfinite(hz))):
        raise ConfigError(f"rate: expected a positive speed-up (and --hz a positive rate), got {rate}, {hz}")
    depth_w = bus.writer(topics.depth, "sensor_msgs/msg/Image", image_qos)
    rgb_w = bus.writer(topics.rgb, "sensor_msgs/msg/Image", image_qos)
    info_w = bus.writer(topics.camera_info, "sensor_msgs/msg/CameraInfo", "sensor_data")
    tf_w = bus.writer("/tf", "tf2_msgs/msg/TFMessage", "tf")
    clock_w = bus.writer("/clock", "rosgraph_msgs/msg/Clock", "default")
    static_w = bus.writer("/tf_static", "tf2_msgs/msg/TFMessage", "latched")
    static_w.write(tf_message(0.0, topics.base_frame, topics.camera_frame, np.asarray(dataset.T_base_camera)))
    timestamps = np.asarray(dataset.timestamps(), np.float64)
    span = float(timestamps[-1] - timestamps[0]) + (float(np.median(np.diff(timestamps))) if len(timestamps) > 1 else 1.0)
    start, t0, sent = time.perf_counter(), float(timestamps[0]) if len(timestamps) else 0.0, 0
    for loop in range(loops):
        for i, frame in enumerate(dataset.frames()):
            if (frames is not None and i >= frames) or stop():
                break
            k = loop * len(timestamps) + i
            t = float(timestamps[i]) + loop * span
            due = start + (k / hz if hz else (t - t0) / rate)
            wait = due - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            clock_w.write(m.make("rosgraph_msgs/msg/Clock", clock=m.stamp_message(t)))
            tf_w.write(tf_message(t, topics.odom_frame, topics.base_frame, T_odom[i]))  # odometry first: the node waits for it
            info_w.write(camera_info_message(t, topics.camera_frame, dataset.intrinsics))
            depth_w.write(image_message(t, topics.camera_frame, np.asarray(frame.depth, np.float32)))
            rgb_w.write(image_message(t, topics.camera_frame, np.asarray(frame.rgb, np.uint8)))
            sent += 1
            if on_frame is not None:
                on_frame(k)
    return sent
