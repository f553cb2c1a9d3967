"""rgbd-mcl: Monte Carlo localization in a coloured 3D point map from an RGBD camera.

The public API, loaded on first use (so ``import rgbd_mcl`` and the command line's ``--help`` stay fast):

>>> from rgbd_mcl import Localizer, read_map, Intrinsics           # doctest: +SKIP
>>> loc = Localizer(read_map("map.ply"), Intrinsics(...), T_base_camera)  # doctest: +SKIP
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

import rgbd_mcl._startup  # noqa: F401  first: a Ctrl-C while the command starts exits 130, quietly
from rgbd_mcl._cache import configure_numba_cache

configure_numba_cache()  # before any kernel module is imported

__version__ = "0.1.0"

#: Public name -> module that defines it.
_EXPORTS = {
    "Localizer": "rgbd_mcl.mcl.localizer",
    "PoseEstimate": "rgbd_mcl.mcl.localizer",
    "FilterConfig": "rgbd_mcl.mcl.filter",
    "LocalizerConfig": "rgbd_mcl.pipeline.config",
    "MotionNoise": "rgbd_mcl.mcl.motion",
    "SensorModel": "rgbd_mcl.mcl.likelihood",
    "RecoveryConfig": "rgbd_mcl.mcl.recovery",
    "Intrinsics": "rgbd_mcl.camera",
    "ColorPointMap": "rgbd_mcl.map.point_map",
    "read_map": "rgbd_mcl.map.io",
    "write_map": "rgbd_mcl.map.io",
    "build_index": "rgbd_mcl.map.index",
    "open_dataset": "rgbd_mcl.datasets",
    "make_executor": "rgbd_mcl.parallel",
    "build_map_from_dataset": "rgbd_mcl.pipeline.localize",
    "simulate_odometry": "rgbd_mcl.datasets.odometry",
    "read_tum": "rgbd_mcl.trajectory",
    "RgbdMclError": "rgbd_mcl.errors",
}

__all__ = [
    "ColorPointMap",
    "FilterConfig",
    "Intrinsics",
    "Localizer",
    "LocalizerConfig",
    "MotionNoise",
    "PoseEstimate",
    "RecoveryConfig",
    "RgbdMclError",
    "SensorModel",
    "__version__",
    "build_index",
    "build_map_from_dataset",
    "make_executor",
    "open_dataset",
    "read_map",
    "read_tum",
    "simulate_odometry",
    "write_map",
]

if TYPE_CHECKING:
    from rgbd_mcl.camera import Intrinsics
    from rgbd_mcl.datasets import open_dataset
    from rgbd_mcl.datasets.odometry import simulate_odometry
    from rgbd_mcl.errors import RgbdMclError
    from rgbd_mcl.map.index import build_index
    from rgbd_mcl.map.io import read_map, write_map
    from rgbd_mcl.map.point_map import ColorPointMap
    from rgbd_mcl.mcl.filter import FilterConfig
    from rgbd_mcl.mcl.likelihood import SensorModel
    from rgbd_mcl.mcl.localizer import Localizer, PoseEstimate
    from rgbd_mcl.mcl.motion import MotionNoise
    from rgbd_mcl.mcl.recovery import RecoveryConfig
    from rgbd_mcl.parallel import make_executor
    from rgbd_mcl.pipeline.config import LocalizerConfig
    from rgbd_mcl.pipeline.localize import build_map_from_dataset
    from rgbd_mcl.trajectory import read_tum


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rgbd_mcl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
