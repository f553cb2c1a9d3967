"""The node's parameters: one place, with defaults and units, read from a ROS 2 params file.

A params file is the YAML that ``ros2 run --ros-args --params-file`` takes::

    rgbd_mcl:
      ros__parameters:
        map: /maps/flat.ply
        particles: 300
        depth_topic: /camera/aligned_depth_to_color/image_raw

(the node name may also be ``/**``). Names and meanings are those of ``rgbd-mcl localize``'s options.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rgbd_mcl.errors import ConfigError

NODE_NAME = "rgbd_mcl"


@dataclass(frozen=True)
class NodeParams:
    """Every parameter of the node; lengths in metres, times in seconds."""

    #: the coloured point map (.ply, .pcd, .npz), metres, in the map frame
    map: str = ""
    particles: int = 200
    #: points of each frame per iteration (|Z'|)
    points: int = 300
    state: str = "planar"
    index: str = "grid"
    seed: int = 0
    strategy: str = "serial"
    threads: int = 1
    #: ignore depth readings beyond this (0: no limit)
    max_depth: float = 0.0
    depth_topic: str = "/camera/depth/image_raw"
    rgb_topic: str = "/camera/color/image_raw"
    camera_info_topic: str = "/camera/color/camera_info"
    #: nav_msgs/Odometry topic; empty: odometry from /tf (odom_frame_id -> base_frame_id)
    odom_topic: str = ""
    #: images as ROS 2 sensor data (best effort: frames may be lost on a busy link) or "reliable"
    image_qos: str = "sensor_data"
    global_frame_id: str = "map"
    odom_frame_id: str = "odom"
    base_frame_id: str = "base_link"
    #: map -> odom is stamped this far ahead of the frame (nav2_amcl's transform_tolerance)
    transform_tolerance: float = 0.1
    #: depth and colour images pair when their stamps differ by at most this
    sync_tolerance: float = 0.02
    #: how long a frame waits for odometry covering its stamp (and, at the start, for CameraInfo and
    #: /tf_static) before it is dropped
    odom_wait: float = 0.25
    #: start pose "x y z qx qy qz qw" in the map frame; empty: wait for /initialpose (or global)
    initial_pose: str = ""
    #: start with global localization over the map's free floor
    global_localization: bool = False
    #: process every frame in order, however far behind (replays and tests); default: the newest only
    process_every_frame: bool = False
    #: publish the particle cloud every this many frames (0: never)
    particle_cloud_every: int = 1

    def __post_init__(self) -> None:
        if self.image_qos not in ("sensor_data", "reliable"):
            raise ConfigError(f"parameter image_qos: expected sensor_data or reliable, got {self.image_qos!r}")
        for name in ("particles", "points", "threads"):
            if getattr(self, name) < 1:
                raise ConfigError(f"parameter {name}: expected a whole number >= 1, got {getattr(self, name)}")
        for name in ("transform_tolerance", "sync_tolerance", "odom_wait", "max_depth"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"parameter {name}: expected seconds or metres >= 0, got {getattr(self, name)}")


def read_params(path: str | Path | None, **overrides: Any) -> NodeParams:
    """NodeParams from a params file (section ``rgbd_mcl`` or ``/**``) and explicit overrides (None skipped)."""
    values: dict[str, Any] = {}
    if path is not None:
        import yaml

        try:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
        except (OSError, yaml.YAMLError) as error:
            raise ConfigError(f"{path}: cannot read a ROS 2 params file: {error}") from error
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping 'rgbd_mcl: ros__parameters: ...'")
        section = data.get(NODE_NAME, data.get("/**"))
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise ConfigError(f"{path}: expected '{NODE_NAME}:' (or '/**:') with 'ros__parameters:' under it")
        values = dict(section["ros__parameters"])
    values.update({k: v for k, v in overrides.items() if v is not None})
    fields = {f.name: f for f in dataclasses.fields(NodeParams)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(f"{path or 'parameters'}: unknown parameter(s) {', '.join(unknown)}; "
                          f"expected some of {', '.join(fields)}")
    typed: dict[str, Any] = {}
    for key, value in values.items():
        want = type(getattr(NodeParams(), key))
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or (want is int and isinstance(value, bool)):
            raise ConfigError(f"{path or 'parameters'}: parameter {key}: expected {want.__name__}, "
                              f"got {value!r}")
        typed[key] = value
    return NodeParams(**typed)
