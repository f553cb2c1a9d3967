"""One summary schema for every run (demo, localize): the figures of a finished or interrupted run.

Every field, with its unit, is listed in the README ("summary.json"). Accuracy fields appear only when
the frame source has ground truth; ``rot_rmse_deg`` is the whole rotation, ``yaw_rmse_deg`` the heading.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rgbd_mcl._types import F64, Bool
from rgbd_mcl.evaluation import ate
from rgbd_mcl.geometry import invert
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.pipeline.config import LocalizerConfig, to_document
from rgbd_mcl.pipeline.consistency import consistency
from rgbd_mcl.pipeline.run import Record, accuracy_summary, timing_summary
from rgbd_mcl.pipeline.snapshots import converged_iteration
from rgbd_mcl.trajectory import Trajectory


def rotation_summary(records: list[Record], gt: F64 | None) -> dict[str, float]:
    """Full-rotation error RMS (degrees) against the frames with ground truth (evaluation.ate); the same
    for the base and a camera rigidly mounted on it."""
    if gt is None or not records:
        return {}
    gt = gt[: len(records)]
    ok: Bool = np.asarray(np.isfinite(gt).all(axis=(1, 2)))
    if not ok.any():
        return {}
    trajectory = trajectory_of(records)
    result = ate(trajectory.subset(ok), Trajectory(trajectory.timestamps[ok], gt[ok]), max_dt=None)
    return {"rot_rmse_deg": result.rot_rmse_deg}


def odometry_ate(
    T_odom: F64, T_map_base_start: F64, gt: F64, planar: bool, T_eval: F64 | None = None
) -> float | None:
    """RMS position error (in the plane for the planar state, as the filter's) of dead reckoning: odometry
    chained from ``T_map_base_start``, the drift the filter had to remove. With ``T_eval`` (e.g.
    T_base_camera) the frame compared is ``T_map_base @ T_eval``, as the estimate's. None without
    ground truth."""
    n = min(len(T_odom), len(gt))
    ok: Bool = np.asarray(np.isfinite(gt[:n]).all(axis=(1, 2)))
    if not ok.any():
        return None
    T_map_odom = np.asarray(T_map_base_start, np.float64) @ invert(T_odom[0])
    dead_reckoning, truth = T_map_odom @ T_odom[:n][ok], gt[:n][ok]
    if T_eval is not None:
        dead_reckoning, truth = dead_reckoning @ T_eval, truth @ T_eval
    d = (dead_reckoning[:, :3, 3] - truth[:, :3, 3])[:, : 2 if planar else 3]
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


def trajectory_of(records: list[Record]) -> Trajectory:
    """The estimates T_map_base of a run as a Trajectory."""
    return Trajectory(np.array([r.timestamp for r in records]), np.stack([r.T_map_base for r in records]))


def run_summary(
    records: list[Record],
    localizer: Localizer,
    *,
    source: str,
    frames: int,
    mode: str,
    T_odom: F64 | None = None,
    groundtruth: F64 | None = None,
    T_map_base_start: F64 | None = None,
    index_build_s: float | None = None,
    wall_s: float | None = None,
    T_eval: F64 | None = None,
    config: LocalizerConfig | None = None,
) -> dict[str, Any]:
    """The figures of a run: what ran, how well (with ground truth) and how fast, and ``config``, the
    LocalizerConfig it ran with (default: the localizer's filter on its own), as the document that replays it.

    ``T_odom`` (n, 4, 4) and ``groundtruth`` (n, 4, 4, NaN rows for frames without) give the odometry-alone
    figure, dead reckoning from ``T_map_base_start`` (default: the first ground-truth pose), compared in the
    frame ``T_map_base @ T_eval`` as the records were (run's ``T_eval``)."""
    cfg = localizer.base_config
    planar = cfg.state == "planar"
    summary: dict[str, Any] = {
        "source": source,
        "frames": frames,
        "iterations": len(records),
        "mode": mode,
        "predict_only_frames": sum(r.points == 0 for r in records),
        "widened_frames": sum(r.estimate.widened for r in records),
        "sideways_frames": 0 if localizer.filter.adaptation is None else localizer.filter.adaptation.sideways,
        "particles": cfg.particles,
        "points": cfg.points,
        "state": cfg.state,
        "seed": cfg.seed,
        **accuracy_summary(records),
        **rotation_summary(records, groundtruth),
        **consistency(records, groundtruth, planar),
        "converged_iteration": converged_iteration(records, T_odom),
    }
    if T_odom is not None and groundtruth is not None and len(records):
        start = groundtruth[0] if T_map_base_start is None else T_map_base_start
        if np.isfinite(start).all():
            summary["odometry_ate_rmse_m"] = odometry_ate(T_odom[: len(records)], start, groundtruth, planar,
                                                         T_eval)
    summary.update(timing_summary(records))
    summary["wall_s"] = wall_s
    summary["index"] = {"name": localizer.index.name, "build_s": index_build_s,
                        "map_points": len(localizer.point_map)}
    executor = localizer.filter.executor
    summary["executor"] = {"name": executor.name, "threads": executor.threads}
    if localizer.recovery is not None:
        summary["recovery"] = localizer.recovery.summary()
    if cfg.adaptive is not None and records:  # KLD sampling: the set sizes after each resampling
        counts = [r.estimate.particles for r in records]
        summary["particle_counts"] = {"max": max(counts), "final": counts[-1], "mean": float(np.mean(counts))}
    summary["config"] = to_document(config or LocalizerConfig(cfg))
    return summary
