"""Drive a localizer over a stream of steps (odometry, observation, optional ground truth).

Pure library code: no files, no progress bars. Callers (the CLI, benchmarks, tests) pass a callback
that sees each iteration's record as soon as it exists, so they can write it out at once.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.estimation import Estimate
from rgbd_mcl.filter import PHASES, MonteCarloLocalizer
from rgbd_mcl.geometry import matrix_from_planar, matrix_from_xyz_rpy, wrap_angle
from rgbd_mcl.motion_model import odometry_increment
from rgbd_mcl.sensor_model import Observation


class Step(NamedTuple):
    """One frame: T_odom_base (4, 4) from odometry, the observation (or None: predict only), and
    T_world_base (4, 4) ground truth when known."""

    timestamp: float
    T_odom_base: F64
    observation: Observation | None
    T_world_base_true: F64 | None = None


class Record(NamedTuple):
    """What one iteration produced; errors are NaN without ground truth."""

    iteration: int
    timestamp: float
    T_world_base: F64
    estimate: Estimate
    timings_ms: dict[str, float]
    points: int
    position_error_m: float
    yaw_error_deg: float


def pose_of_state(state: F64) -> F64:
    """T_world_base (4, 4) of one filter state (planar or 6-DOF)."""
    if state.size == 3:
        return np.asarray(matrix_from_planar(state[0], state[1], state[2]))
    return np.asarray(matrix_from_xyz_rpy(state[:3], state[3:]))


def pose_errors(T_est: F64, T_true: F64 | None, planar: bool) -> tuple[float, float]:
    """Position error (m; in the plane for planar states) and heading error (deg) of an estimate."""
    if T_true is None:
        return float("nan"), float("nan")
    d = T_est[:3, 3] - T_true[:3, 3]
    pos = float(np.hypot(d[0], d[1]) if planar else np.linalg.norm(d))
    if planar:
        yaw = float(wrap_angle(np.arctan2(T_est[1, 0], T_est[0, 0]) - np.arctan2(T_true[1, 0], T_true[0, 0])))
        return pos, abs(np.rad2deg(yaw))
    R = T_est[:3, :3].T @ T_true[:3, :3]
    return pos, float(np.rad2deg(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


def run(
    localizer: MonteCarloLocalizer, steps: Iterable[Step], on_record: Callable[[Record, Step], Any] | None = None
) -> list[Record]:
    """Run the filter over ``steps``; the first step only corrects (there is no motion before it).
    ``on_record(record, step)`` sees each iteration as soon as it is done."""
    records: list[Record] = []
    previous: F64 | None = None
    planar = localizer.config.state == "planar"
    for step in steps:
        T_u = np.eye(4) if previous is None else odometry_increment(previous, step.T_odom_base)
        previous = step.T_odom_base
        est = localizer.step(T_u, step.observation)
        T_est = pose_of_state(est.state)
        pos, yaw = pose_errors(T_est, step.T_world_base_true, planar)
        n_points = 0 if step.observation is None else min(len(step.observation), localizer.config.points)
        record = Record(localizer.iteration - 1, step.timestamp, T_est, est, dict(localizer.timings_ms),
                        n_points, pos, yaw)
        records.append(record)
        if on_record is not None:
            on_record(record, step)
    return records


def timing_summary(records: list[Record]) -> dict[str, Any]:
    """Median and mean iteration time, per-phase medians and the rate they allow."""
    if not records:
        return {}
    per_phase = {p: np.array([r.timings_ms[p] for r in records]) for p in PHASES}
    total = sum(per_phase.values())
    median = float(np.median(total))
    return {
        "iteration_ms_median": median,
        "iteration_ms_mean": float(np.mean(total)),
        "iteration_ms_p95": float(np.percentile(total, 95)),
        "phase_ms_median": {p: float(np.median(v)) for p, v in per_phase.items()},
        "hz": 1000.0 / median if median > 0 else float("inf"),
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
