"""Is the reported covariance honest? Consistency of the estimates against ground truth.

A filter's covariance is consistent when its errors are as large as it says: the normalised estimation
error squared e^T P^-1 e then averages the state's dimension, and the true position falls inside the
2-sigma ellipse (Mahalanobis distance <= 2) in 1 - exp(-2) = 86.5 % of iterations for a planar position,
73.9 % for a 3-D one. Far more: the covariance is too wide (under-confident); far fewer: too narrow.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import chi2

from rgbd_mcl._types import F64
from rgbd_mcl.geometry import wrap_angle, xyz_rpy_from_matrix
from rgbd_mcl.mcl.state import PLANAR_ROWS
from rgbd_mcl.pipeline.run import Record

#: Mahalanobis radius of the "2-sigma" ellipse.
SIGMA_RADIUS = 2.0


def pose_vectors(T: F64) -> F64:
    """(x, y, z, roll, pitch, yaw) rows (n, 6) of poses (n, 4, 4): the order of the reported covariance."""
    xyz, rpy = xyz_rpy_from_matrix(T)
    return np.concatenate([xyz, rpy], axis=-1)


def _mahalanobis_sq(error: F64, covariance: F64) -> float:
    try:
        return float(error @ np.linalg.solve(covariance, error))
    except np.linalg.LinAlgError:  # a collapsed cluster: any error at all is infinitely unlikely
        return 0.0 if not error.any() else float("inf")


def consistency(records: list[Record], groundtruth: F64 | None, planar: bool) -> dict[str, Any]:
    """``covariance_2sigma_fraction``: share of iterations with ground truth whose true position lies in
    the 2-sigma ellipse (planar: x-y; 6-DOF: the x-y-z ellipsoid) of the reported covariance, beside the
    share a consistent covariance gives (``covariance_2sigma_expected``); ``nees_mean`` (and median) of
    the whole state (planar: x, y, yaw; 6-DOF: all six), expected ``nees_dof``. Empty without ground truth."""
    if groundtruth is None or not records:
        return {}
    state_rows = list(PLANAR_ROWS) if planar else list(range(6))
    pos_rows = [0, 1] if planar else [0, 1, 2]
    gt = np.asarray(groundtruth, np.float64)[: len(records)]
    ok = np.flatnonzero(np.isfinite(gt).all(axis=(1, 2)))
    if not ok.size:
        return {}
    errors = pose_vectors(np.stack([records[i].T_map_base for i in ok])) - pose_vectors(gt[ok])
    errors[:, 3:] = wrap_angle(errors[:, 3:])
    inside, nees = [], []
    for i, e in zip(ok, errors, strict=True):
        cov = np.asarray(records[i].estimate.covariance, np.float64)
        inside.append(_mahalanobis_sq(e[pos_rows], cov[np.ix_(pos_rows, pos_rows)]) <= SIGMA_RADIUS**2)
        nees.append(_mahalanobis_sq(e[state_rows], cov[np.ix_(state_rows, state_rows)]))
    values = np.array(nees)
    return {
        "covariance_2sigma_fraction": float(np.mean(inside)),
        "covariance_2sigma_expected": float(chi2.cdf(SIGMA_RADIUS**2, len(pos_rows))),
        "nees_mean": float(np.mean(values)),
        "nees_median": float(np.median(values)),
        "nees_dof": len(state_rows),
    }
