"""RGBD datasets, one loader per format, all behind the ``Dataset`` protocol.

``open_dataset(path, kind=None, **options)`` picks the loader by ``kind`` or by what ``path`` holds:

- ``tum``: a folder with ``rgb.txt`` (TUM RGB-D layout), rgbd_mcl.datasets.tum.TumRgbd;
- ``rosbag``: a ROS 1 ``.bag`` file or a ROS 2 folder with ``metadata.yaml``, rgbd_mcl.datasets.rosbag;
- ``sim``: the simulated apartment, ``path`` being ``sim`` or ``sim:<route>``.

Loaders are imported only when chosen, so a missing optional dependency (rosbags) only matters to the
format that needs it.
"""

from __future__ import annotations

import inspect
import os
from importlib import import_module
from pathlib import Path
from typing import Any

from rgbd_mcl.camera import RGBDFrame
from rgbd_mcl.datasets.base import Dataset, Step
from rgbd_mcl.errors import ConfigError, DatasetError

#: Dataset kind -> "module:class"; every class implements Dataset and takes (path-like, **options).
_REGISTRY: dict[str, str] = {
    "tum": "rgbd_mcl.datasets.tum:TumRgbd",
    "rosbag": "rgbd_mcl.datasets.rosbag:RosbagDataset",
    "sim": "rgbd_mcl.sim.dataset:SimulatedApartment",
}
DATASET_KINDS: tuple[str, ...] = tuple(_REGISTRY)


def detect_kind(path: str | os.PathLike[str]) -> str:
    """The dataset kind of ``path`` from what it holds; DatasetError when nothing matches."""
    text = str(path)
    p = Path(path)
    if (text == "sim" or text.startswith("sim:")) and not p.exists():
        return "sim"
    if p.is_dir() and (p / "rgb.txt").is_file():
        return "tum"
    if (p.is_file() and p.suffix == ".bag") or (p.is_dir() and (p / "metadata.yaml").is_file()):
        return "rosbag"
    if p.is_file() and p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").is_file():
        return "rosbag"
    if not p.exists():
        raise DatasetError(f"{p}: no such dataset")
    raise DatasetError(
        f"{p}: unrecognised dataset; expected a TUM folder (rgb.txt), a ROS 1 .bag, a ROS 2 bag folder "
        "(metadata.yaml) or 'sim[:route]'"
    )


def open_dataset(path: str | os.PathLike[str], kind: str | None = None, **options: Any) -> Dataset:
    """Open ``path`` with the loader for ``kind`` (detected when None); ``options`` go to the loader."""
    kind = detect_kind(path) if kind is None else kind
    if kind not in _REGISTRY:
        raise ConfigError(f"dataset kind: expected one of {', '.join(DATASET_KINDS)}, got {kind!r}")
    module_name, cls_name = _REGISTRY[kind].split(":")
    try:
        cls = getattr(import_module(module_name), cls_name)
    except ImportError as e:
        raise ConfigError(f"dataset kind {kind!r} is not available: {e}") from e
    accepted = inspect.signature(cls).parameters
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ConfigError(
            f"{kind} dataset: unknown option(s) {', '.join(unknown)}; it takes "
            f"{', '.join(n for n in accepted if n not in ('path', 'root'))}"
        )
    if kind == "sim":
        route = str(path).partition(":")[2] or options.pop("route", "localization")
        dataset = cls(route=route, **options)
    else:
        dataset = cls(path, **options)
    if not isinstance(dataset, Dataset):
        raise ConfigError(f"{cls_name} does not implement the Dataset protocol")
    return dataset


__all__ = ["DATASET_KINDS", "Dataset", "RGBDFrame", "Step", "detect_kind", "open_dataset"]
