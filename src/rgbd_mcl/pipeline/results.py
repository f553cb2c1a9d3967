"""A run's results folder, written as the run goes so an interrupted run keeps what it computed.

Layout: ``trajectory.txt`` (T_map_base), ``trajectory_camera.txt`` (T_map_camera), ``groundtruth.txt``
(T_map_base), ``groundtruth_camera.txt``, ``odometry.txt`` (T_odom_base; TUM format, one line per
iteration, flushed), ``iterations.jsonl`` (one JSON record per iteration, flushed) and ``summary.json`` (rewritten
atomically, so it is always valid JSON).
"""

from __future__ import annotations

import json
import math
import os
from datetime import datetime
from pathlib import Path
from typing import Any, Self, TextIO

import numpy as np

from rgbd_mcl.datasets.base import Step
from rgbd_mcl.pipeline.run import Record
from rgbd_mcl.trajectory import TumWriter


def new_run_folder(root: str | os.PathLike[str], prefix: str = "", *, latest: bool = True) -> Path:
    """A fresh ``root/<prefix><timestamp>/`` folder; with ``latest``, ``root/latest`` points at it now
    (else call link_latest once the run has finished, so ``latest`` never names a failed run)."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    stamp = prefix + datetime.now().strftime("%Y%m%d-%H%M%S")
    run, n = root / stamp, 1
    while run.exists():
        n += 1
        run = root / f"{stamp}-{n}"
    run.mkdir()
    if latest:
        link_latest(run)
    return run


def link_latest(run: Path) -> None:
    """Point ``run.parent/latest`` at ``run``, atomically."""
    root = run.parent
    tmp = root / f".latest-{os.getpid()}"
    try:
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(run.name, target_is_directory=True)
        os.replace(tmp, root / "latest")  # atomic, so a reader never finds "latest" missing
    except OSError:
        tmp.unlink(missing_ok=True)  # no symlinks on this file system: the run itself is what matters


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


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically (a temporary file beside it, then rename): readers, and an interrupted run,
    never see half a file. NaN and infinity become null; numpy values become plain ones."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(_jsonable(data), indent=2) + "\n")
    os.replace(tmp, path)


class RunWriter:
    """Appends each iteration to the folder's files as soon as it exists."""

    def __init__(self, folder: Path, T_base_camera: np.ndarray | None = None) -> None:
        self.folder = folder
        self.T_base_camera = np.eye(4) if T_base_camera is None else np.asarray(T_base_camera, np.float64)
        self.trajectory = TumWriter(folder / "trajectory.txt")
        self.trajectory_camera = TumWriter(folder / "trajectory_camera.txt")
        self.groundtruth = TumWriter(folder / "groundtruth.txt")
        self.groundtruth_camera = TumWriter(folder / "groundtruth_camera.txt")
        self.odometry = TumWriter(folder / "odometry.txt")
        self._log: TextIO = open(folder / "iterations.jsonl", "w", encoding="utf-8")  # noqa: SIM115

    def write(self, record: Record, step: Step) -> None:
        self.trajectory.write(record.timestamp, record.T_map_base)
        self.trajectory_camera.write(record.timestamp, record.T_map_base @ self.T_base_camera)
        self.odometry.write(record.timestamp, step.T_odom_base)
        if step.T_map_base_true is not None:
            self.groundtruth.write(record.timestamp, step.T_map_base_true)
            self.groundtruth_camera.write(record.timestamp, step.T_map_base_true @ self.T_base_camera)
        line = {"iteration": record.iteration, "timestamp": record.timestamp,
                "state": record.estimate.state, "cluster_weight": record.estimate.cluster_weight,
                "points": record.points, "position_error_m": record.position_error_m,
                "yaw_error_deg": record.yaw_error_deg, "timings_ms": record.timings_ms}
        self._log.write(json.dumps(_jsonable(line)) + "\n")
        self._log.flush()

    def close(self) -> None:
        for w in (self.trajectory, self.trajectory_camera, self.groundtruth, self.groundtruth_camera,
                  self.odometry):
            w.close()
        self._log.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
