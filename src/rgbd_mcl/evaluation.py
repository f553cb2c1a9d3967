"""Trajectory error (ATE, RPE), timestamp association and timing statistics, in pure numpy.

No files and no plotting here: readers live in :mod:`rgbd_mcl.trajectory`, plots in ``viz``. The
definitions follow the TUM RGB-D benchmark and evo, so numbers can be compared with published ones:

- ATE: per matched pose, the translation error ``|t_est - t_gt|`` (metres) after an optional alignment,
  plus the rotation angle of ``R_gt^T R_est`` and the planar yaw difference (degrees).
- RPE: for pose pairs ``(i, i + delta)``, the error of the estimated relative motion against the true
  one, ``E = (T_gt_i^-1 T_gt_j)^-1 (T_est_i^-1 T_est_j)``: ``|E_t|`` metres and ``angle(E_R)`` degrees.

A localizer estimates poses in the map's own frame, so ATE is computed without alignment by default;
``align="se3"`` or ``"sim3"`` (Umeyama) is for odometry and SLAM outputs that live in their own frame.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np

from rgbd_mcl._types import F64, I64
from rgbd_mcl.errors import ConfigError, DatasetError
from rgbd_mcl.geometry import wrap_angle
from rgbd_mcl.trajectory import Trajectory

Alignment = Literal["se3", "sim3"]

#: TUM's associate.py default; camera and motion-capture clocks at 30 Hz / 100 Hz fall well inside it.
DEFAULT_MAX_DT = 0.02


class AteResult(NamedTuple):
    """Absolute trajectory error over ``n`` matched poses; translations in metres, angles in degrees."""

    rmse: float
    mean: float
    median: float
    max: float
    errors: F64  # (n,) translation error per matched pose, metres
    rot_rmse_deg: float
    yaw_rmse_deg: float
    rot_errors_deg: F64  # (n,) angle of R_gt^T R_est
    yaw_errors_deg: F64  # (n,) signed yaw_est - yaw_gt, wrapped to [-180, 180)
    timestamps: F64  # (n,) timestamps of the matched estimate poses, seconds
    T_align: F64  # (4, 4) [[s R, t], [0, 1]] applied to the estimate (identity without alignment)
    scale: float


class RpeResult(NamedTuple):
    """Relative pose error over ``m`` pose pairs ``delta`` matched frames apart."""

    trans_rmse: float
    trans_mean: float
    trans_median: float
    trans_max: float
    rot_rmse_deg: float
    rot_mean_deg: float
    trans_errors: F64  # (m,) metres
    rot_errors_deg: F64  # (m,) degrees
    pairs: I64  # (m, 2) indices of the matched poses in each pair


class TimingStats(NamedTuple):
    """Summary of duration samples, in the samples' unit (milliseconds by convention)."""

    n: int
    mean: float
    median: float
    p95: float
    max: float


# ------------------------------------------------------------------------------------------- association


def associate(
    ts_a: F64, ts_b: F64, max_dt: float = DEFAULT_MAX_DT, *, offset: float = 0.0
) -> tuple[I64, I64]:
    """One-to-one nearest-timestamp matching, as TUM's associate.py does it.

    Candidate pairs with ``|a - (b + offset)| <= max_dt`` (seconds) are taken greedily from the smallest
    difference up, each timestamp used at most once. Returns index arrays ``(ia, ib)`` sorted by ``ia``.
    """
    a = np.asarray(ts_a, np.float64).ravel()
    b = np.asarray(ts_b, np.float64).ravel() + offset
    if not max_dt >= 0:
        raise ConfigError(f"max_dt: expected a time difference >= 0 seconds, got {max_dt}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise DatasetError("associate: expected finite timestamps, found NaN or inf")
    order = np.argsort(b, kind="stable")
    b_sorted = b[order]
    lo = np.searchsorted(b_sorted, a - max_dt, side="left")
    hi = np.searchsorted(b_sorted, a + max_dt, side="right")
    counts = hi - lo
    # All candidate pairs (ia, position in b_sorted), built without a Python loop.
    ia = np.repeat(np.arange(len(a)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    jb_sorted = np.repeat(lo, counts) + (np.arange(int(counts.sum())) - first)
    dt = np.abs(a[ia] - b_sorted[jb_sorted])
    keep = dt <= max_dt  # the search bounds are computed in floats; re-check the exact condition
    ia, jb, dt = ia[keep], order[jb_sorted[keep]], dt[keep]
    used_a = np.zeros(len(a), bool)
    used_b = np.zeros(len(b), bool)
    out_a: list[int] = []
    out_b: list[int] = []
    for k in np.lexsort((jb, ia, dt)).tolist():
        i, j = int(ia[k]), int(jb[k])
        if not (used_a[i] or used_b[j]):
            used_a[i] = used_b[j] = True
            out_a.append(i)
            out_b.append(j)
    result_a, result_b = np.array(out_a, np.int64), np.array(out_b, np.int64)
    by_a = np.argsort(result_a, kind="stable")
    return result_a[by_a], result_b[by_a]


def _matched(estimate: Trajectory, groundtruth: Trajectory, max_dt: float | None) -> tuple[F64, F64, F64]:
    """(timestamps, estimate poses, ground-truth poses) of the matched pairs."""
    if max_dt is None:
        if len(estimate) != len(groundtruth):
            raise DatasetError(
                f"estimate has {len(estimate)} poses, ground truth {len(groundtruth)}; with max_dt=None "
                "they are paired by index and must have equal length"
            )
        return estimate.timestamps, estimate.poses, groundtruth.poses
    ie, ig = associate(estimate.timestamps, groundtruth.timestamps, max_dt)
    if len(ie) == 0:
        raise DatasetError(
            f"no estimate pose lies within max_dt={max_dt} s of a ground-truth pose; check the clocks "
            "(offset) or the time ranges"
        )
    return estimate.timestamps[ie], estimate.poses[ie], groundtruth.poses[ig]


# --------------------------------------------------------------------------------------------- alignment


def umeyama(src: F64, dst: F64, *, with_scale: bool = False) -> tuple[F64, F64, float]:
    """Least-squares ``(R, t, s)`` with ``dst ~ s R src + t`` for points (n, 3) (Umeyama 1991).

    Raises DatasetError when the points do not span at least a plane (rotation not determined).
    """
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise DatasetError(f"umeyama: expected two (n, 3) point sets, got {src.shape} and {dst.shape}")
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    U, d, Vt = np.linalg.svd(cov)
    if np.count_nonzero(d > 1e-12 * max(d[0], 1e-300)) < 2:
        raise DatasetError(
            f"alignment needs matched positions spanning a plane; {len(src)} poses along a line or a point "
            "leave the rotation undetermined"
        )
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0  # a reflection fits better; take the best proper rotation instead
    R = U @ S @ Vt
    s = float(np.trace(np.diag(d) @ S) / (xs * xs).sum(axis=1).mean()) if with_scale else 1.0
    return R, mu_d - s * R @ mu_s, s


def yaw_errors_deg(R_est: F64, R_true: F64) -> F64:
    """Signed error about the world's up axis (+z), degrees, of rotations (n, 3, 3) or (3, 3): the twist
    of R_est R_true^T about z (swing-twist), so the tilt part of a 6-DOF error does not count as heading;
    for rotations about z alone it is the heading difference."""
    R = np.asarray(R_est, np.float64) @ np.swapaxes(np.asarray(R_true, np.float64), -1, -2)
    w = np.sqrt(np.maximum(0.0, 1.0 + np.trace(R, axis1=-2, axis2=-1))) / 2.0
    safe = np.where(w > 1e-9, w, 1.0)
    qz = np.where(w > 1e-9, (R[..., 1, 0] - R[..., 0, 1]) / (4.0 * safe),
                  np.sqrt(np.maximum(0.0, 1.0 - R[..., 0, 0] - R[..., 1, 1] + R[..., 2, 2])) / 2.0)
    return np.degrees(wrap_angle(2.0 * np.arctan2(qz, w)))


def _rotation_angle_deg(R: F64) -> F64:
    """Angles (...,) of rotation matrices (..., 3, 3), via atan2 to stay accurate for small angles."""
    sin_axis = 0.5 * np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1
    )
    cos = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    angle: F64 = np.degrees(np.arctan2(np.linalg.norm(sin_axis, axis=-1), cos))
    return angle


def _rms(x: F64) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


# ---------------------------------------------------------------------------------------------- metrics


def ate(
    estimate: Trajectory,
    groundtruth: Trajectory,
    *,
    align: Alignment | None = None,
    max_dt: float | None = DEFAULT_MAX_DT,
) -> AteResult:
    """Absolute trajectory error of ``estimate`` against ``groundtruth`` (both T_world_frame).

    Poses are matched by timestamp within ``max_dt`` seconds (``None``: by index, equal lengths).
    ``align`` fits the estimate onto the ground truth first: ``"se3"`` rigidly, ``"sim3"`` with scale.
    """
    if align not in (None, "se3", "sim3"):
        raise ConfigError(f"align: expected None, 'se3' or 'sim3', got {align!r}")
    t, est, gt = _matched(estimate, groundtruth, max_dt)
    R, shift, s = np.eye(3), np.zeros(3), 1.0
    if align is not None:
        R, shift, s = umeyama(est[:, :3, 3], gt[:, :3, 3], with_scale=align == "sim3")
    est_R = R @ est[:, :3, :3]
    est_t = s * est[:, :3, 3] @ R.T + shift
    errors = np.linalg.norm(est_t - gt[:, :3, 3], axis=1)
    rot = _rotation_angle_deg(np.swapaxes(gt[:, :3, :3], 1, 2) @ est_R)
    yaw = yaw_errors_deg(est_R, gt[:, :3, :3])
    T_align = np.eye(4)
    T_align[:3, :3], T_align[:3, 3] = s * R, shift
    return AteResult(
        rmse=_rms(errors),
        mean=float(errors.mean()),
        median=float(np.median(errors)),
        max=float(errors.max()),
        errors=errors,
        rot_rmse_deg=_rms(rot),
        yaw_rmse_deg=_rms(yaw),
        rot_errors_deg=rot,
        yaw_errors_deg=yaw,
        timestamps=t,
        T_align=T_align,
        scale=s,
    )


def rpe(
    estimate: Trajectory,
    groundtruth: Trajectory,
    *,
    delta: int = 1,
    all_pairs: bool = False,
    max_dt: float | None = DEFAULT_MAX_DT,
) -> RpeResult:
    """Relative pose error over pairs ``delta`` matched frames apart; needs no alignment.

    With ``all_pairs=False`` (evo's default) the pairs are (0, d), (d, 2d), ...; with ``True`` every
    (i, i + d), as TUM's evaluate_rpe.py does.
    """
    if not (isinstance(delta, int | np.integer) and delta >= 1):
        raise ConfigError(f"delta: expected a whole number of frames >= 1, got {delta!r}")
    _, est, gt = _matched(estimate, groundtruth, max_dt)
    n = len(est)
    starts = np.arange(0, n - delta) if all_pairs else np.arange(0, n, delta)[:-1]
    starts = starts[starts + delta < n]
    if len(starts) == 0:
        raise DatasetError(f"RPE with delta={delta} needs more than {delta} matched poses, got {n}")
    i, j = starts, starts + delta
    rel_est = _relative(est[i], est[j])
    rel_gt = _relative(gt[i], gt[j])
    E_R = np.swapaxes(rel_gt[:, :3, :3], 1, 2) @ rel_est[:, :3, :3]
    E_t = np.einsum("nji,nj->ni", rel_gt[:, :3, :3], rel_est[:, :3, 3] - rel_gt[:, :3, 3])
    trans = np.linalg.norm(E_t, axis=1)
    rot = _rotation_angle_deg(E_R)
    return RpeResult(
        trans_rmse=_rms(trans),
        trans_mean=float(trans.mean()),
        trans_median=float(np.median(trans)),
        trans_max=float(trans.max()),
        rot_rmse_deg=_rms(rot),
        rot_mean_deg=float(rot.mean()),
        trans_errors=trans,
        rot_errors_deg=rot,
        pairs=np.stack([i, j], axis=1).astype(np.int64),
    )


def _relative(T_w_a: F64, T_w_b: F64) -> F64:
    """T_a_b = T_w_a^-1 T_w_b for batches (n, 4, 4) of rigid transforms."""
    Rt = np.swapaxes(T_w_a[:, :3, :3], 1, 2)
    out = np.zeros_like(T_w_a)
    out[:, :3, :3] = Rt @ T_w_b[:, :3, :3]
    out[:, :3, 3] = np.einsum("nij,nj->ni", Rt, T_w_b[:, :3, 3] - T_w_a[:, :3, 3])
    out[:, 3, 3] = 1.0
    return out


def timing_stats(samples_ms: F64 | list[float]) -> TimingStats:
    """Count, mean, median, 95th percentile (linear interpolation) and max of duration samples."""
    x = np.asarray(samples_ms, np.float64).ravel()
    if len(x) == 0:
        raise DatasetError("timing_stats: expected at least one sample, got none")
    if not np.isfinite(x).all():
        raise DatasetError("timing_stats: expected finite samples, found NaN or inf")
    return TimingStats(
        n=len(x),
        mean=float(x.mean()),
        median=float(np.median(x)),
        p95=float(np.percentile(x, 95)),
        max=float(x.max()),
    )
