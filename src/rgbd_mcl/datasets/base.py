"""What every frame source offers the localizer: frames, intrinsics, extrinsics, odometry, ground truth."""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.camera import Intrinsics, RGBDFrame
from rgbd_mcl.errors import DatasetError
from rgbd_mcl.geometry import is_rigid
from rgbd_mcl.mcl.observation import Observation


class Step(NamedTuple):
    """What a frame source yields for one frame: the odometry pose T_odom_base (4, 4) at ``timestamp``,
    the sensor reading (a whole RGBDFrame, points already sampled as an Observation, or None: predict
    only), and T_map_base (4, 4) ground truth when known."""

    timestamp: float
    T_odom_base: F64
    sensor: RGBDFrame | Observation | None
    T_map_base_true: F64 | None = None


@runtime_checkable
class Dataset(Protocol):
    """A recording to map from or localize in. Poses are (n, 4, 4) transforms, timestamps in seconds."""

    name: str
    intrinsics: Intrinsics
    #: T_base_camera (4, 4); identity for a hand-held camera whose "base" is the camera itself.
    T_base_camera: F64

    def __len__(self) -> int: ...

    def frames(self) -> Iterator[RGBDFrame]:
        """Frames in time order."""
        ...

    def timestamps(self) -> F64: ...

    def groundtruth(self) -> F64 | None:
        """T_world_base for every frame, or None when the dataset has none."""
        ...

    def odometry(self) -> F64 | None:
        """T_odom_base for every frame (odometry's own drifting frame), or None."""
        ...


#: Farthest a camera may sit from its base (m): a mount is on the robot, and a value past this is a
#: typo or a hostile file (at 1e300 m every later product overflows into warnings and a wrong message).
MAX_MOUNT_OFFSET_M = 100.0


def checked_mount(T_base_camera: object, source: str = "") -> F64:
    """T_base_camera (4, 4) as float64 when it is a rigid transform with the camera within
    MAX_MOUNT_OFFSET_M of the base; else a DatasetError naming ``source`` (an option, a bag's /tf_static)
    when given."""
    T = np.asarray(T_base_camera, np.float64)
    where = f"{source}: " if source else ""
    if T.shape != (4, 4):
        raise DatasetError(f"{where}T_base_camera: expected a (4, 4) transform, got {T.shape}")
    if not is_rigid(T):
        raise DatasetError(f"{where}T_base_camera: expected a rigid transform (finite, orthonormal rotation)")
    offset = math.hypot(*T[:3, 3])  # no overflow at 1e300, as a norm's squares would
    if offset > MAX_MOUNT_OFFSET_M:
        raise DatasetError(f"{where}T_base_camera puts the camera {offset:.3g} m from the base; expected a "
                           f"mount on the robot, within {MAX_MOUNT_OFFSET_M:g} m")
    return T


def warn_unpaired(source: object, pairs: int, colour: tuple[str, int], depth: tuple[str, int], max_dt: float) -> None:
    """Say how many colour and depth images (``(where, how many)`` each) found no partner within
    ``max_dt`` seconds and were left out: a reader says what it drops."""
    if pairs < max(colour[1], depth[1]):
        warnings.warn(f"{source}: {pairs:,} frames: {colour[1] - pairs:,} of {colour[1]:,} colour images ({colour[0]}) "
                      f"and {depth[1] - pairs:,} of {depth[1]:,} depth images ({depth[0]}) have no partner within "
                      f"max_dt={max_dt} s and are left out", stacklevel=3)
