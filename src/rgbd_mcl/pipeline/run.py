"""The one loop: any frame source's steps through a Localizer, one record per frame.

Pure library code: no files, no progress bars. Callers (the CLI, studies, tests) pass a callback that
sees each record as soon as it exists, so they can write it out at once.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any, NamedTuple, Protocol

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.camera import RGBDFrame
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.evaluation import timing_stats, yaw_errors_deg
from rgbd_mcl.geometry import wrap_angle
from rgbd_mcl.mcl.filter import PHASES
from rgbd_mcl.mcl.localizer import Localizer, PoseEstimate
from rgbd_mcl.pipeline.profile import StageProfile


class Record(NamedTuple):
    """What one frame produced; errors are NaN without ground truth."""

    iteration: int
    timestamp: float
    T_map_base: F64
    estimate: PoseEstimate
    timings_ms: dict[str, float]
    points: int
    position_error_m: float
    yaw_error_deg: float

    @property
    def iteration_ms(self) -> float:
        return float(sum(self.timings_ms[p] for p in PHASES))


def pose_errors(
    T_est: F64, T_true: F64 | None, planar: bool, T_offset: F64 | None = None
) -> tuple[float, float]:
    """Position error (m; in the plane for planar states) and error about the up axis (deg) of an
    estimate; with ``T_offset`` (e.g. T_base_camera) both poses are first moved by it (T @ T_offset),
    so a camera's ground truth is compared with the camera's estimate."""
    if T_true is None:
        return float("nan"), float("nan")
    if T_offset is not None:
        T_est, T_true = T_est @ T_offset, T_true @ T_offset
    d = T_est[:3, 3] - T_true[:3, 3]
    pos = float(np.hypot(d[0], d[1]) if planar else np.linalg.norm(d))
    if planar:
        yaw = float(wrap_angle(np.arctan2(T_est[1, 0], T_est[0, 0]) - np.arctan2(T_true[1, 0], T_true[0, 0])))
        return pos, abs(np.rad2deg(yaw))
    return pos, abs(float(yaw_errors_deg(T_est[:3, :3], T_true[:3, :3])))


def feed(localizer: Localizer, step: Step) -> PoseEstimate:
    """One step into the localizer: a whole frame is sampled there, an Observation goes in as it is."""
    if isinstance(step.sensor, RGBDFrame):
        return localizer.update(step.timestamp, step.T_odom_base, step.sensor.depth, step.sensor.rgb)
    return localizer.update_observation(step.timestamp, step.T_odom_base, step.sensor)


class RunObserver(Protocol):
    """Sees the localizer itself after each frame (particle snapshots, a 3-D recording): what a record
    does not carry, such as the particle set, is read from it before the next frame moves it."""

    def __call__(self, localizer: Localizer, record: Record, step: Step, /) -> None: ...


def run(
    localizer: Localizer,
    steps: Iterable[Step],
    on_record: Callable[[Record, Step], Any] | None = None,
    observers: Sequence[RunObserver] = (),
    T_eval: F64 | None = None,
    profile: StageProfile | None = None,
) -> list[Record]:
    """Run ``localizer`` over ``steps``; ``on_record(record, step)`` sees each frame as soon as it is done,
    then each of ``observers`` with the localizer. Errors compare ``T_map_base @ T_eval`` (default: the
    base itself; T_base_camera: the camera). ``profile`` gets each frame's wait for its step and the
    time ``on_record`` and the observers took (writing)."""
    records: list[Record] = []
    planar = localizer.config.state == "planar"
    source = iter(steps)
    while True:
        t0 = time.perf_counter()
        step = next(source, None)
        if step is None:
            return records
        t1 = time.perf_counter()
        pose = feed(localizer, step)
        pos, yaw = pose_errors(pose.T_map_base, step.T_map_base_true, planar, T_eval)
        record = Record(pose.iteration, pose.stamp, pose.T_map_base, pose, pose.timings_ms, pose.points, pos, yaw)
        records.append(record)
        t2 = time.perf_counter()
        if on_record is not None:
            on_record(record, step)
        for observer in observers:
            observer(localizer, record, step)
        if profile is not None:
            profile.wait.append((t1 - t0) * 1e3)
            profile.write.append((time.perf_counter() - t2) * 1e3)


def timing_summary(records: list[Record]) -> dict[str, Any]:
    """Median, mean and p95 iteration time, per-phase medians and the rate they allow."""
    if not records:
        return {}
    stats = timing_stats([r.iteration_ms for r in records])
    return {
        "iteration_ms_median": stats.median,
        "iteration_ms_mean": stats.mean,
        "iteration_ms_p95": stats.p95,
        "phase_ms_median": {p: timing_stats([r.timings_ms[p] for r in records]).median for p in PHASES},
        "hz": 1000.0 / stats.median if stats.median > 0 else float("inf"),
    }


def accuracy_summary(records: list[Record]) -> dict[str, Any]:
    """ATE (no alignment: the localizer shares the map's frame) and heading error of a run."""
    pos = np.array([r.position_error_m for r in records])
    yaw = np.array([r.yaw_error_deg for r in records])
    if not records or np.isnan(pos).all():
        return {}
    return {
        "ate_rmse_m": float(np.sqrt(np.nanmean(pos**2))),
        "ate_max_m": float(np.nanmax(pos)),
        "ate_median_m": float(np.nanmedian(pos)),
        "yaw_rmse_deg": float(np.sqrt(np.nanmean(yaw**2))),
        "final_error_m": float(pos[-1]),
    }
