"""A run's results folder, written as the run goes so an interrupted run keeps what it computed.

Layout: ``trajectory.txt``, ``groundtruth.txt``, ``odometry.txt`` (TUM format, one line per iteration,
flushed), ``iterations.jsonl`` (one JSON record per iteration, flushed) and ``summary.json`` (rewritten
atomically, so it is always valid JSON).
"""

from __future__ import annotations

import json
import math
import os
from datetime import datetime
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.runner import Record
from rgbd_mcl.trajectory import TumWriter


def new_run_folder(root: str | os.PathLike[str]) -> Path:
    """``root/<timestamp>/``, with ``root/latest`` pointing at it."""
    root = Path(root)
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    folder = root / stamp
    suffix = 1
    while folder.exists():
        folder = root / f"{stamp}-{suffix}"
        suffix += 1
    folder.mkdir(parents=True)
    latest = root / "latest"
    if latest.is_symlink() or latest.exists():
        latest.unlink()
    latest.symlink_to(folder.name)
    return folder


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write JSON atomically (temporary file, then rename): readers never see half a file."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n")
    os.replace(tmp, path)


class RunWriter:
    """Appends each iteration to the folder's files as soon as it exists."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.trajectory = TumWriter(folder / "trajectory.txt")
        self.groundtruth = TumWriter(folder / "groundtruth.txt")
        self.odometry = TumWriter(folder / "odometry.txt")
        self._log: TextIO = open(folder / "iterations.jsonl", "w", encoding="utf-8")  # noqa: SIM115

    def write(self, record: Record, T_odom_base: F64, T_world_base_true: F64 | None) -> None:
        self.trajectory.write(record.timestamp, record.T_world_base)
        self.odometry.write(record.timestamp, T_odom_base)
        if T_world_base_true is not None:
            self.groundtruth.write(record.timestamp, T_world_base_true)
        line = {"iteration": record.iteration, "timestamp": record.timestamp,
                "state": record.estimate.state, "cluster_weight": record.estimate.cluster_weight,
                "points": record.points, "position_error_m": record.position_error_m,
                "yaw_error_deg": record.yaw_error_deg, "timings_ms": record.timings_ms}
        self._log.write(json.dumps(_jsonable(line)) + "\n")
        self._log.flush()

    def close(self) -> None:
        for w in (self.trajectory, self.groundtruth, self.odometry):
            w.close()
        self._log.close()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
