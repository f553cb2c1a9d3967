"""The filter's answer: the weighted mean of the dominant particle cluster and its covariance."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.geometry import wrap_angle


class Estimate(NamedTuple):
    """``state`` (D,) as the filter's state rows; ``covariance`` (D, D); ``cluster_weight`` in [0, 1] is
    the share of the weight in the dominant cluster (near 1 once the filter has converged)."""

    state: F64
    covariance: F64
    cluster_weight: float


def angle_rows(dim: int) -> slice:
    """Rows of the state that are angles: yaw for planar, roll/pitch/yaw for 6-DOF."""
    return slice(2, 3) if dim == 3 else slice(3, 6)


def normalised_weights(log_weights: F64) -> F64:
    w = np.exp(log_weights - np.max(log_weights))
    return w / w.sum()


def effective_sample_size(log_weights: F64) -> float:
    """1 / sum(w_i^2) of the normalised weights: N for uniform weights, 1 when one particle holds all."""
    w = normalised_weights(log_weights)
    return float(1.0 / np.dot(w, w))


def weighted_mean(states: F64, w: F64, reference: F64) -> F64:
    """Weighted mean of states (D, n); angles are averaged as offsets from ``reference`` (circular)."""
    ang = angle_rows(states.shape[0])
    centred = states.copy()
    centred[ang] = reference[ang, None] + wrap_angle(states[ang] - reference[ang, None])
    mean = centred @ w / w.sum()
    mean[ang] = wrap_angle(mean[ang])
    return np.asarray(mean)


def estimate(states: F64, log_weights: F64, radius: float = 0.5, angle: float = 0.6, rounds: int = 3) -> Estimate:
    """Mean shift from the most likely particle: particles within ``radius`` metres and ``angle`` radians
    of the current centre form the cluster, whose weighted mean becomes the next centre."""
    w = normalised_weights(log_weights)
    dim = states.shape[0]
    ang = angle_rows(dim)
    pos = slice(0, 2 if dim == 3 else 3)
    centre = states[:, int(np.argmax(w))].copy()
    members = np.ones(states.shape[1], bool)
    for _ in range(rounds):
        near = np.linalg.norm(states[pos] - centre[pos, None], axis=0) < radius
        near &= np.all(np.abs(wrap_angle(states[ang] - centre[ang, None])) < angle, axis=0)
        if not near.any():
            break
        members = near
        centre = weighted_mean(states[:, members], w[members], centre)
    wm = w[members]
    diff = states[:, members] - centre[:, None]
    diff[ang] = wrap_angle(diff[ang])
    cov = (diff * wm) @ diff.T / max(wm.sum(), 1e-300)
    return Estimate(centre, cov, float(wm.sum()))
