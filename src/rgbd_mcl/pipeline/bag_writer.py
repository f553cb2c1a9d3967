"""A run's results as a ROS 2 bag (``localize --out-bag DIR``): ``/amcl_pose`` with the covariance,
``/particle_cloud`` and ``map -> odom`` on ``/tf``, the topics the node publishes live, so Foxglove and
``ros2 bag play`` show an offline run as they would the robot's. Written with rosbags (extra ``rosbag``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Self

import numpy as np

from rgbd_mcl import rosmsg
from rgbd_mcl._types import F64
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.pipeline.run import Record

POSE, POSES, TF = rosmsg.POSE_WITH_COVARIANCE, rosmsg.POSE_ARRAY, rosmsg.TF_MESSAGE


class Ros2BagWriter:
    """Appends each frame's estimate; ``close()`` (also on Ctrl-C, via ``with``) writes the bag's metadata."""

    def __init__(self, path: str | os.PathLike[str], *, map_frame: str = "map", odom_frame: str = "odom",
                 transform_tolerance: float = 0.1, storage: str = "sqlite3") -> None:
        try:
            from rosbags.rosbag2 import StoragePlugin, Writer
            from rosbags.typesys import Stores, get_typestore
        except ImportError as error:
            raise ConfigError(f"--out-bag needs rosbags: pip install 'rgbd-mcl[rosbag]' ({error})") from error
        path = Path(path)
        if path.exists():
            raise ConfigError(f"{path}: exists; --out-bag writes a new ROS 2 bag folder and never overwrites one")
        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self.frames = (map_frame, odom_frame)
        self.tolerance = transform_tolerance
        plugins = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}
        if storage not in plugins:
            raise ConfigError(f"--out-bag-storage: expected sqlite3 or mcap, got {storage!r}")
        self._writer = Writer(path, version=9, storage_plugin=plugins[storage])
        self._writer.open()
        self._pose = self._writer.add_connection("/amcl_pose", POSE, typestore=self.ts)
        self._cloud = self._writer.add_connection("/particle_cloud", POSES, typestore=self.ts)
        self._tf = self._writer.add_connection("/tf", TF, typestore=self.ts)

    def _types(self, name: str) -> Any:
        return self.ts.types[name]

    def _write(self, connection: Any, t: float, name: str, msg: Any) -> None:
        self._writer.write(connection, round(t * 1e9), self.ts.serialize_cdr(msg, name))

    def write(self, record: Record, step: Step, particles: F64 | None = None) -> None:
        """One frame: the estimate (record), its odometry (step) and the particles' poses (N, 4, 4)."""
        t, (map_frame, odom_frame) = record.timestamp, self.frames
        self._write(self._pose, t, POSE, rosmsg.pose_with_covariance(
            t, map_frame, record.T_map_base, record.estimate.covariance, self._types))
        T_map_odom = rosmsg.map_to_odom(record.T_map_base, step.T_odom_base)
        self._write(self._tf, t, TF, rosmsg.tf_message([(t + self.tolerance, map_frame, odom_frame, T_map_odom)],
                                                       self._types))
        if particles is not None:
            self._write(self._cloud, t, POSES, rosmsg.particle_cloud(t, map_frame, particles, np.ones(len(particles)),
                                                                     self._types, POSES))

    def observe(self, localizer: Any, record: Record, step: Step) -> None:
        """The pipeline's observer hook (rgbd_mcl.pipeline.run.RunObserver): the frame with its particles."""
        self.write(record, step, localizer.particles()[0])

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
