"""Is the reported covariance honest? Consistency of the estimates against ground truth.

A filter's covariance is consistent when its errors are as large as it says: the normalised estimation
error squared e^T P^-1 e then averages the state's dimension, and the true position falls inside the
2-sigma ellipse (Mahalanobis distance <= 2) in 1 - exp(-2) = 86.5 % of iterations for a planar position,
73.9 % for a 3-D one. Far more: the covariance is too wide (under-confident); far fewer: too narrow.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from rgbd_mcl._types import F64
from rgbd_mcl.mcl.state import PLANAR_ROWS
from rgbd_mcl.pipeline.run import Record

#: Mahalanobis radius of the "2-sigma" ellipse.
SIGMA_RADIUS = 2.0


def tangent_errors(T_estimate: F64, T_true: F64) -> F64:
    """Errors (n, 6) of estimates (n, 4, 4) in the tangent the covariance is over: the position in the
    map frame and the rotation vector -log(R_estimate^T R_true) in the estimate's own frame (not Euler
    differences in the map frame: those mix the axes of a tilted camera and change with the map's up)."""
    R_est, R_true = T_estimate[:, :3, :3], T_true[:, :3, :3]
    rotation = -Rotation.from_matrix(np.transpose(R_est, (0, 2, 1)) @ R_true).as_rotvec()
    return np.concatenate([T_estimate[:, :3, 3] - T_true[:, :3, 3], rotation], axis=1)


def _mahalanobis_sq(error: F64, covariance: F64) -> float:
    try:
        return float(error @ np.linalg.solve(covariance, error))
    except np.linalg.LinAlgError:  # a collapsed cluster: any error at all is infinitely unlikely
        return 0.0 if not error.any() else float("inf")


def consistency(records: list[Record], groundtruth: F64 | None, planar: bool) -> dict[str, Any]:
    """``covariance_2sigma_fraction``: share of iterations with ground truth whose true position lies in
    the 2-sigma ellipse (planar: x-y; 6-DOF: the x-y-z ellipsoid) of the reported covariance, beside the
    share a consistent covariance gives (``covariance_2sigma_expected``); ``nees_mean`` (and median) of
    the whole state (planar: x, y, yaw; 6-DOF: all six), expected ``nees_dof``; ``log_score_mean``, the mean
    log density of the truth under the Gaussian of the estimate and its covariance (a proper scoring rule:
    higher is better, and only a covariance both narrow and honest scores well). Empty without ground truth.
    ``groundtruth`` is T_map_base, as the covariance is the base's."""
    if groundtruth is None or not records:
        return {}
    state_rows = list(PLANAR_ROWS) if planar else list(range(6))
    pos_rows = [0, 1] if planar else [0, 1, 2]
    gt = np.asarray(groundtruth, np.float64)[: len(records)]
    ok = np.flatnonzero(np.isfinite(gt).all(axis=(1, 2)))
    if not ok.size:
        return {}
    errors = tangent_errors(np.stack([records[i].T_map_base for i in ok]), gt[ok])
    inside, nees, score = [], [], []
    for i, e in zip(ok, errors, strict=True):
        cov = np.asarray(records[i].estimate.covariance, np.float64)
        inside.append(_mahalanobis_sq(e[pos_rows], cov[np.ix_(pos_rows, pos_rows)]) <= SIGMA_RADIUS**2)
        state_cov = cov[np.ix_(state_rows, state_rows)]
        nees.append(_mahalanobis_sq(e[state_rows], state_cov))
        sign, logdet = np.linalg.slogdet(state_cov)
        score.append(-0.5 * (nees[-1] + logdet + len(state_rows) * np.log(2 * np.pi)) if sign > 0 else -np.inf)
    values = np.array(nees)
    return {
        "covariance_2sigma_fraction": float(np.mean(inside)),
        "covariance_2sigma_expected": float(chi2.cdf(SIGMA_RADIUS**2, len(pos_rows))),
        "nees_mean": float(np.mean(values)),
        "nees_median": float(np.median(values)),
        "nees_dof": len(state_rows),
        "log_score_mean": float(np.mean(score)),
    }
