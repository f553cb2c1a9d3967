"""A run's results as a ROS 2 bag (``localize --out-bag DIR``): ``/amcl_pose`` with the covariance,
``/particle_cloud`` and ``map -> odom`` on ``/tf``, the topics the node publishes live, so Foxglove and
``ros2 bag play`` show an offline run as they would the robot's. Written with rosbags (extra ``rosbag``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Self

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import invert, xyz_quat_from_matrix
from rgbd_mcl.pipeline.run import Record

POSE = "geometry_msgs/msg/PoseWithCovarianceStamped"
POSES = "geometry_msgs/msg/PoseArray"
TF = "tf2_msgs/msg/TFMessage"


class Ros2BagWriter:
    """Appends each frame's estimate; ``close()`` (also on Ctrl-C, via ``with``) writes the bag's metadata."""

    def __init__(self, path: str | os.PathLike[str], *, map_frame: str = "map", odom_frame: str = "odom",
                 transform_tolerance: float = 0.1) -> None:
        try:
            from rosbags.rosbag2 import Writer
            from rosbags.typesys import Stores, get_typestore
        except ImportError as error:
            raise ConfigError(f"--out-bag needs rosbags: pip install 'rgbd-mcl[rosbag]' ({error})") from error
        path = Path(path)
        if path.exists():
            raise ConfigError(f"{path}: exists; --out-bag writes a new ROS 2 bag folder and never overwrites one")
        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self.frames = (map_frame, odom_frame)
        self.tolerance = transform_tolerance
        self._writer = Writer(path, version=9)
        self._writer.open()
        self._pose = self._writer.add_connection("/amcl_pose", POSE, typestore=self.ts)
        self._cloud = self._writer.add_connection("/particle_cloud", POSES, typestore=self.ts)
        self._tf = self._writer.add_connection("/tf", TF, typestore=self.ts)

    def _msg(self, name: str, **fields: Any) -> Any:
        return self.ts.types[name](**fields)

    def _header(self, t: float, frame: str) -> Any:
        sec = int(np.floor(t))
        stamp = self._msg("builtin_interfaces/msg/Time", sec=sec, nanosec=min(round((t - sec) * 1e9), 999_999_999))
        return self._msg("std_msgs/msg/Header", stamp=stamp, frame_id=frame)

    def _pose_of(self, T: F64) -> Any:
        xyz, q = xyz_quat_from_matrix(np.asarray(T, np.float64))
        return self._msg("geometry_msgs/msg/Pose",
                         position=self._msg("geometry_msgs/msg/Point", x=xyz[0], y=xyz[1], z=xyz[2]),
                         orientation=self._msg("geometry_msgs/msg/Quaternion", x=q[0], y=q[1], z=q[2], w=q[3]))

    def _write(self, connection: Any, t: float, name: str, msg: Any) -> None:
        self._writer.write(connection, round(t * 1e9), self.ts.serialize_cdr(msg, name))

    def write(self, record: Record, step: Step, particles: F64 | None = None) -> None:
        """One frame: the estimate (record), its odometry (step) and the particles' poses (N, 4, 4)."""
        t, (map_frame, odom_frame) = record.timestamp, self.frames
        cov = np.asarray(record.estimate.covariance, np.float64).reshape(-1)
        self._write(self._pose, t, POSE, self._msg(
            POSE, header=self._header(t, map_frame),
            pose=self._msg("geometry_msgs/msg/PoseWithCovariance", pose=self._pose_of(record.T_map_base), covariance=cov)))
        T_map_odom = record.T_map_base @ invert(step.T_odom_base)
        xyz, q = xyz_quat_from_matrix(T_map_odom)
        transform = self._msg("geometry_msgs/msg/Transform",
                              translation=self._msg("geometry_msgs/msg/Vector3", x=xyz[0], y=xyz[1], z=xyz[2]),
                              rotation=self._msg("geometry_msgs/msg/Quaternion", x=q[0], y=q[1], z=q[2], w=q[3]))
        self._write(self._tf, t, TF, self._msg(TF, transforms=[self._msg(
            "geometry_msgs/msg/TransformStamped", header=self._header(t + self.tolerance, map_frame),
            child_frame_id=odom_frame, transform=transform)]))
        if particles is not None:
            self._write(self._cloud, t, POSES, self._msg(POSES, header=self._header(t, map_frame),
                                                         poses=[self._pose_of(T) for T in particles]))

    def observe(self, localizer: Any, record: Record, step: Step) -> None:
        """The pipeline's observer hook (rgbd_mcl.pipeline.run.RunObserver): the frame with its particles."""
        self.write(record, step, localizer.particles()[0])

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
