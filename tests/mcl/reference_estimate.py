"""The estimate as numpy states it: the slow reference that rgbd_mcl.mcl.estimation's compiled kernel
is checked against (tests/mcl/test_estimation.py). Kept out of the package: nothing there calls it."""

from __future__ import annotations

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.geometry import wrap_angle
from rgbd_mcl.mcl.estimation import Estimate
from rgbd_mcl.mcl.state import PLANAR_DIM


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
    w = np.exp(log_weights - np.max(log_weights))
    w = w / w.sum()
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
