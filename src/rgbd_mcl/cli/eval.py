"""``rgbd-mcl eval``: ATE and RPE of an estimated TUM trajectory against ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rgbd_mcl._files import creating
from rgbd_mcl.cli import validate
from rgbd_mcl.cli.inputs import UP_AXES
from rgbd_mcl.errors import DatasetError


def evaluate(
    estimate: Path, groundtruth: Path, align: str | None, max_dt: float, delta: int, up: str = "z"
) -> dict[str, Any]:
    """The figures ``eval`` prints, under the runner's summary names where they exist; the yaw error is
    the one about ``up`` (both trajectories are turned so that it points along z; nothing else changes)."""
    import numpy as np

    from rgbd_mcl.evaluation import ate, rpe
    from rgbd_mcl.frames import UpAxis
    from rgbd_mcl.trajectory import Trajectory, read_tum

    axis = UpAxis.of(up)
    est, gt = (Trajectory(t.timestamps, axis.to_work(t.poses)) for t in (read_tum(estimate), read_tum(groundtruth)))
    for path, trajectory in ((estimate, est), (groundtruth, gt)):
        if len(trajectory) == 0:
            raise DatasetError(f"{path}: holds no poses; expected a TUM trajectory (a run that stopped before "
                              "its first frame writes none: see its summary.json)")
    a = ate(est, gt, align=align, max_dt=max_dt)  # type: ignore[arg-type]
    summary: dict[str, Any] = {
        "estimate": str(estimate),
        "groundtruth": str(groundtruth),
        "align": align,
        "up": up,
        "matched": len(a.errors),
        "ate_rmse_m": a.rmse,
        "ate_mean_m": a.mean,
        "ate_median_m": a.median,
        "ate_max_m": a.max,
        "rot_rmse_deg": a.rot_rmse_deg,
        "yaw_rmse_deg": a.yaw_rmse_deg,
        "scale": a.scale,
    }
    if not np.isfinite(a.rmse):
        raise DatasetError(f"{estimate}: the errors against {groundtruth} overflow (ATE RMSE {a.rmse}); "
                           "expected coordinates in metres")
    if len(a.errors) > delta:
        r = rpe(est, gt, delta=delta, max_dt=max_dt)
        summary.update(rpe_delta=delta, rpe_trans_rmse_m=r.trans_rmse, rpe_rot_rmse_deg=r.rot_rmse_deg)
    return summary


def run_eval(args: argparse.Namespace) -> int:
    from rgbd_mcl.pipeline.results import write_json

    validate.input_file(args.estimate, "estimate", "trajectory file")
    validate.input_file(args.groundtruth, "groundtruth", "trajectory file")
    validate.output_file(args.json, "--json")
    s = evaluate(args.estimate, args.groundtruth, args.align, args.max_dt, args.delta, args.up)
    how = "no alignment" if s["align"] is None else f"{s['align']} alignment (scale {s['scale']:.4f})"
    print(f"{s['matched']} matched poses, {how}")
    print(
        f"ATE  RMSE {100 * s['ate_rmse_m']:.2f} cm  mean {100 * s['ate_mean_m']:.2f} cm  "
        f"median {100 * s['ate_median_m']:.2f} cm  max {100 * s['ate_max_m']:.2f} cm  "
        f"rotation RMSE {s['rot_rmse_deg']:.2f} deg  yaw RMSE {s['yaw_rmse_deg']:.2f} deg"
    )
    if "rpe_trans_rmse_m" in s:
        print(
            f"RPE  (delta {s['rpe_delta']} frames) translation RMSE {100 * s['rpe_trans_rmse_m']:.2f} cm  "
            f"rotation RMSE {s['rpe_rot_rmse_deg']:.2f} deg"
        )
    else:
        print(f"RPE  none: --delta {args.delta} needs more than {args.delta} matched poses")
    if args.json is not None:
        with creating(args.json) as tmp:
            write_json(tmp, s)
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("eval", help="ATE and RPE of a TUM trajectory against ground truth")
    p.add_argument("estimate", type=validate.path_arg, help="estimated trajectory (TUM)")
    p.add_argument("groundtruth", type=validate.path_arg, help="ground-truth trajectory (TUM)")
    p.add_argument(
        "--align",
        choices=("se3", "sim3"),
        default=None,
        help="fit the estimate onto the ground truth first (default none: a localizer shares the map frame)",
    )
    # beyond a second, poses of different places pair up: a 30 Hz camera's frames are 33 ms apart
    p.add_argument("--max-dt", type=validate.number(0.0, 1.0, open_low=True), default=0.02,
                   help="timestamp matching tolerance, seconds (at most 1)")
    p.add_argument("--delta", type=validate.POSITIVE, default=1, help="RPE pose-pair spacing in matched frames")
    p.add_argument("--up", choices=UP_AXES, default="z",
                   help="the world's up axis, about which the yaw error is measured (default z)")
    p.add_argument("--json", type=validate.new_file_arg, default=None, help="also write the figures here")
    p.set_defaults(run=run_eval)
