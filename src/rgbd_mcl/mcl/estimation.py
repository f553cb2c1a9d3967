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
from rgbd_mcl.geometry import wrap_angle
from rgbd_mcl.mcl.state import PLANAR_DIM


class Estimate(NamedTuple):
    """``state`` (3,) or (7,) as the filter's state rows; ``covariance`` (3, 3) over x, y, yaw or (6, 6)
    over x, y, z and the rotation vector in the mean's frame (roll, pitch, yaw for a level base and
    small spreads); ``cluster_weight`` in [0, 1] is the share of the weight in the dominant cluster (near
    1 once the filter has converged)."""

    state: F64
    covariance: F64
    cluster_weight: float


def normalised_weights(log_weights: F64) -> F64:
    w = np.exp(log_weights - np.max(log_weights))
    return w / w.sum()


def effective_sample_size(log_weights: F64) -> float:
    """1 / sum(w_i^2) of the normalised weights: N for uniform weights, 1 when one particle holds all."""
    w = normalised_weights(log_weights)
    return float(1.0 / np.dot(w, w))


def weighted_mean(states: F64, w: F64, reference: F64) -> F64:
    """Weighted mean of states (D, n): yaw averaged as offsets from ``reference`` (circular), or
    quaternions by their principal eigenvector, signed like ``reference``'s."""
    if states.shape[0] == PLANAR_DIM:
        centred = states.copy()
        centred[2] = reference[2] + wrap_angle(states[2] - reference[2])
        mean = centred @ w / w.sum()
        mean[2] = wrap_angle(mean[2])
        return np.asarray(mean)
    w = w / w.sum()
    q = states[3:]
    _, vectors = np.linalg.eigh((q * w) @ q.T)
    mean_q = vectors[:, -1]
    mean_q = mean_q if mean_q @ reference[3:] >= 0 else -mean_q
    return np.concatenate([states[:3] @ w, mean_q / np.linalg.norm(mean_q)])


def rotation_offsets(states: F64, centre: F64) -> F64:
    """Rotation vectors (3, n) of log(R_centre^T R_i) for 6-DOF states (7, n): each particle's rotation
    seen from ``centre``'s frame; their norm is the geodesic angle."""
    from scipy.spatial.transform import Rotation  # lazily: scipy.spatial is slow to import

    rel = Rotation.from_quat(centre[3:]).inv() * Rotation.from_quat(states[3:].T)
    return np.asarray(rel.as_rotvec().T)


def tangent_offsets(states: F64, centre: F64) -> F64:
    """Offsets (d, n) of states (D, n) from ``centre`` in the tangent space: x, y, wrapped yaw, or
    x, y, z and rotation_offsets."""
    diff = states[:3] - centre[:3, None]
    if states.shape[0] == PLANAR_DIM:
        diff[2] = wrap_angle(diff[2])
        return diff
    return np.vstack([diff, rotation_offsets(states, centre)])


def estimate(states: F64, log_weights: F64, radius: float = 0.5, angle: float = 0.6, rounds: int = 3) -> Estimate:
    """Mean shift from the most likely particle: particles within ``radius`` metres and ``angle`` radians
    (yaw, or the whole rotation of a 6-DOF state) of the current centre form the cluster, whose weighted
    mean becomes the next centre."""
    w = normalised_weights(log_weights)
    planar = states.shape[0] == PLANAR_DIM
    pos = slice(0, 2 if planar else 3)
    centre = states[:, int(np.argmax(w))].copy()
    members = np.ones(states.shape[1], bool)
    for _ in range(rounds):
        near = np.linalg.norm(states[pos] - centre[pos, None], axis=0) < radius
        if planar:
            near &= np.abs(wrap_angle(states[2] - centre[2])) < angle
        else:
            near &= np.linalg.norm(rotation_offsets(states, centre), axis=0) < angle
        if not near.any():
            break
        members = near
        centre = weighted_mean(states[:, members], w[members], centre)
    wm = w[members]
    diff = tangent_offsets(states[:, members], centre)
    cov = (diff * wm) @ diff.T / max(wm.sum(), 1e-300)
    return Estimate(centre, cov, float(wm.sum()))
