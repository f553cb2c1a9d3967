"""What every frame source offers the localizer: frames, intrinsics, extrinsics, odometry, ground truth."""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple, Protocol, runtime_checkable

from rgbd_mcl._types import F64
from rgbd_mcl.camera import Intrinsics, RGBDFrame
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
