"""The filter's answer: the weighted mean of the dominant particle cluster and its covariance.

Planar states average yaw as offsets from the cluster centre (circular). 6-DOF states average their
quaternions by the principal eigenvector of sum_i w_i q_i q_i^T (Markley et al. 2007), which is blind to
the sign of each q_i and the minimiser of the weighted chordal distance; their covariance is over the
position and the rotation vector log(R_mean^T R_i) in the mean's own frame.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.mcl._estimate_kernels import estimate as compiled


class Estimate(NamedTuple):
    """``state`` (3,) or (7,) as the filter's state rows; ``covariance`` (3, 3) over x, y, yaw or (6, 6)
    over x, y, z and the rotation vector in the mean's frame (roll, pitch, yaw for a level base and
    small spreads); ``cluster_weight`` in [0, 1] is the share of the weight in the dominant cluster (near
    1 once the filter has converged)."""

    state: F64
    covariance: F64
    cluster_weight: float


def normalised_weights(log_weights: F64) -> F64:
    log_weights = np.asarray(log_weights)
    w = np.exp(log_weights - log_weights.max())
    return np.asarray(w / w.sum(), np.float64)


def effective_sample_size(log_weights: F64) -> float:
    """1 / sum(w_i^2) of the normalised weights: N for uniform weights, 1 when one particle holds all."""
    w = normalised_weights(log_weights)
    return float(1.0 / np.dot(w, w))


def point_likelihood(point_log_likelihood: F64, top: int, outlier: float = 0.0) -> float:
    """Mean per-point likelihood of the ``top`` best particles above the sensor model's ``outlier``
    floor, in [0, 1]: (p - outlier) / (1 - outlier), so that the ratios mean the same whatever floor the
    sensor model has (a point no map point explains scores 0, not the floor)."""
    p = (np.exp(np.asarray(point_log_likelihood, np.float64)) - outlier) / (1.0 - outlier)
    k = min(max(1, top), p.size)
    return max(float(np.mean(np.partition(p, p.size - k)[p.size - k :])), 1e-12)


def estimate(states: F64, log_weights: F64, radius: float = 0.5, angle: float = 0.6, rounds: int = 3) -> Estimate:
    """Mean shift from the most likely particle: particles within ``radius`` metres and ``angle`` radians
    (yaw, or the whole rotation of a 6-DOF state) of the current centre form the cluster, whose weighted
    mean becomes the next centre; the covariance is the cluster's, over its tangent offsets. Compiled
    (rgbd_mcl.mcl._estimate_kernels): one call per iteration."""
    centre, cov, weight = compiled(np.ascontiguousarray(states, np.float64),
                                   np.ascontiguousarray(log_weights, np.float64), float(radius), float(angle),
                                   int(rounds))
    return Estimate(centre, cov, float(weight))
