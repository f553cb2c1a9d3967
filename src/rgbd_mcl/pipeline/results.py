"""A run's results folder, written as the run goes so an interrupted run keeps what it computed.

Layout: ``trajectory.txt`` (T_map_base), ``trajectory_camera.txt`` (T_map_camera), ``groundtruth.txt``
(T_map_base), ``groundtruth_camera.txt``, ``odometry.txt`` (T_odom_base; TUM format, one line per
iteration, flushed), ``iterations.jsonl`` (one JSON record per iteration, flushed: the state, its 6x6
``covariance`` over x, y, z, roll, pitch, yaw, ``ess``, ``particles``, ``points``, errors and
``timings_ms`` per phase) and ``summary.json`` (rewritten
atomically, so it is always valid JSON).
"""

from __future__ import annotations

import json
import math
import os
import socket
import warnings
from datetime import datetime
from pathlib import Path
from typing import Any, Self, TextIO

import numpy as np

from rgbd_mcl._files import replacing, writing_named
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.pipeline.run import Record
from rgbd_mcl.trajectory import TumWriter


def unique_folder(root: str | os.PathLike[str], stamp: str) -> Path:
    """Create ``root/<stamp>/`` (``<stamp>-2``, ... when taken) and return it. mkdir itself decides, so
    two processes starting in the same second never share (or crash on) one folder."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    for n in range(1, 100_000):
        run = root / (stamp if n == 1 else f"{stamp}-{n}")
        try:
            run.mkdir()
        except FileExistsError:
            continue
        return run
    raise FileExistsError(f"{root}: no free run folder name for {stamp}")


def new_run_folder(root: str | os.PathLike[str], prefix: str = "", *, latest: bool = True) -> Path:
    """A fresh ``root/<prefix><timestamp>/`` folder; with ``latest``, ``root/latest`` points at it now
    (else call link_latest once the run has finished, so ``latest`` never names a failed run)."""
    run = unique_folder(root, prefix + datetime.now().strftime("%Y%m%d-%H%M%S"))
    if latest:
        link_latest(run)
    return run


def link_latest(run: Path) -> None:
    """Point ``run.parent/latest`` at ``run``, atomically. ``latest`` is replaced only when it is a
    symlink (or missing): a user's own file or folder of that name is left alone, with a warning."""
    root = run.parent
    latest = root / "latest"
    if os.path.lexists(latest) and not latest.is_symlink():
        warnings.warn(f"{latest} is not a symlink (yours?); left as it is, the run is in {run}", stacklevel=2)
        return
    tmp = root / f".latest-{os.getpid()}"
    try:
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(run.name, target_is_directory=True)
        os.replace(tmp, latest)  # atomic, so a reader never finds "latest" missing
    except OSError:
        tmp.unlink(missing_ok=True)  # no symlinks on this file system: the run itself is what matters


#: The statuses of a run that has not ended (or ended unable to say so).
UNFINISHED = ("starting", "running")


def running_status(status: str = "running") -> dict[str, Any]:
    """A summary's status while its run goes on (one of UNFINISHED), and the process running it: nothing
    can write the end of a run killed by SIGKILL (the out-of-memory killer, ``kill -9``) or a power loss,
    so a reader tells that run from one still going by its process (run_ended_unsaid)."""
    return {"status": status, "process": {"pid": os.getpid(), "host": socket.gethostname()}}


def run_ended_unsaid(summary: dict[str, Any]) -> bool | None:
    """For a summary of a run not ended (UNFINISHED): whether its process is gone (True) or still there
    (False); None when this machine cannot tell (another host, a summary that names no process) or the
    run has ended."""
    process = summary.get("process")
    if summary.get("status") not in UNFINISHED or not isinstance(process, dict):
        return None
    pid, host = process.get("pid"), process.get("host")
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0 or host != socket.gethostname():
        return None
    try:
        os.kill(pid, 0)  # signal 0: only whether the process exists
    except (ProcessLookupError, OverflowError):  # gone, or a pid no process can have
        return True
    except PermissionError:  # there, another user's
        pass
    return False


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
    with replacing(path) as tmp:
        tmp.write_text(json.dumps(_jsonable(data), indent=2) + "\n")


def overwrite_json(path: Path, data: Any) -> None:
    """Write JSON over ``path`` in place: a run's last status on a full disk, where the atomic copy finds no
    room and truncating the old file frees what the new one needs."""
    with open(path, "w", encoding="utf-8") as f:
        f.write(json.dumps(_jsonable(data), indent=2) + "\n")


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
        self._log_path = folder / "iterations.jsonl"
        self._log: TextIO = open(self._log_path, "w", encoding="utf-8")  # noqa: SIM115

    def write(self, record: Record, step: Step) -> None:
        self.trajectory.write(record.timestamp, record.T_map_base)
        self.trajectory_camera.write(record.timestamp, record.T_map_base @ self.T_base_camera)
        self.odometry.write(record.timestamp, step.T_odom_base)
        if step.T_map_base_true is not None:
            self.groundtruth.write(record.timestamp, step.T_map_base_true)
            self.groundtruth_camera.write(record.timestamp, step.T_map_base_true @ self.T_base_camera)
        line = {"iteration": record.iteration, "timestamp": record.timestamp,
                "state": record.estimate.state, "covariance": record.estimate.covariance,
                "cluster_weight": record.estimate.cluster_weight, "ess": record.estimate.ess,
                "widened": record.estimate.widened, "particles": record.estimate.particles, "points": record.points, "position_error_m": record.position_error_m,
                "yaw_error_deg": record.yaw_error_deg, "timings_ms": record.timings_ms}
        with writing_named(self._log_path):  # a full disk says it of no file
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
