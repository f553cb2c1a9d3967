"""What every dataset offers the localizer: frames, intrinsics, extrinsics, odometry, ground truth."""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple, Protocol, runtime_checkable

from rgbd_mcl._types import F32, F64, U8
from rgbd_mcl.camera import Intrinsics


class RGBDFrame(NamedTuple):
    """One registered RGBD frame: depth (h, w) float32 metres (0 = no reading), rgb (h, w, 3) uint8."""

    timestamp: float
    depth: F32
    rgb: U8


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
