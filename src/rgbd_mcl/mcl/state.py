"""The filter's state rows and the poses they stand for.

A planar state is (x, y, yaw) of base_link in the map frame. A 6-DOF state is (x, y, z, qx, qy, qz, qw):
the position and a unit quaternion (xyzw, as TUM and ROS write them), which, unlike roll/pitch/yaw, has
no singular orientation (a camera looking straight up or down, a y-up world's heading of +-90 deg).

Noise, spreads and covariances live in the tangent space: 3 values (x, y, yaw) for the planar state,
6 for the 6-DOF one (x, y, z and a rotation vector in the base's own frame). For a level base and small
angles that rotation vector is (d roll, d pitch, d yaw), so covariances reported outside the filter are
6x6 over x, y, z, roll, pitch, yaw, as nav2_amcl's ``amcl_pose`` carries them: a planar state leaves z,
roll and pitch at zero.
"""

from __future__ import annotations

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.geometry import (
    matrix_from_planar,
    matrix_from_xyz_quat,
    planar_from_matrix,
    wrap_angle,
    xyz_quat_from_matrix,
)

#: Tangent dimensions (noise, spread, covariance) of the two states.
PLANAR_DIM, FULL_DIM = 3, 6
#: State rows of the 6-DOF state: a quaternion takes one row more than its tangent.
FULL_ROWS = 7
#: Rows of a planar state within the 6-DOF tangent order x, y, z, roll, pitch, yaw.
PLANAR_ROWS = (0, 1, 5)
_PLANAR_BLOCK = np.ix_(PLANAR_ROWS, PLANAR_ROWS)  # where a planar covariance sits in a 6x6 one


def rows_of(dim: int) -> int:
    """State rows for a tangent dimension (3 -> 3, 6 -> 7)."""
    return FULL_ROWS if dim == FULL_DIM else PLANAR_DIM


def state_from_matrix(T_map_base: F64, dim: int) -> F64:
    """A filter state (3,) or (7,) from a pose (4, 4); ``dim`` is the tangent dimension, 3 or 6."""
    if dim == PLANAR_DIM:
        return planar_from_matrix(T_map_base)
    xyz, q = xyz_quat_from_matrix(T_map_base)
    return np.concatenate([xyz, q])


def matrix_from_state(state: F64) -> F64:
    """T_map_base (4, 4) of one filter state (planar or 6-DOF)."""
    if state.size == PLANAR_DIM:
        return np.asarray(matrix_from_planar(state[0], state[1], state[2]))
    return np.asarray(matrix_from_xyz_quat(state[:3], state[3:] / np.linalg.norm(state[3:])))


def matrices_from_states(states: F64) -> F64:
    """T_map_base (N, 4, 4) of planar (3, N) or 6-DOF (7, N) states."""
    if states.shape[0] == PLANAR_DIM:
        return np.asarray(matrix_from_planar(states[0], states[1], states[2]))
    q = states[3:].T
    return np.asarray(matrix_from_xyz_quat(states[:3].T, q / np.linalg.norm(q, axis=1, keepdims=True)))


def perturbed_states(state: F64, noise: F64) -> F64:
    """States (D, n) of ``state`` moved by tangent ``noise`` (d, n): added for the planar state (yaw
    wrapped); for the 6-DOF one added to the position and composed as q * exp(r) on the rotation."""
    from scipy.spatial.transform import Rotation  # lazily: scipy.spatial is slow to import

    if state.size == PLANAR_DIM:
        out = np.ascontiguousarray(state[:, None] + noise)
        out[2] = wrap_angle(out[2])
        return out
    rot = Rotation.from_quat(state[3:]) * Rotation.from_rotvec(noise[3:].T)
    return np.ascontiguousarray(np.vstack([state[:3, None] + noise[:3], rot.as_quat().T]))


def level_states(xy: F64, yaw: F64, z: float) -> F64:
    """6-DOF states (7, n) of a base standing level at height ``z``: positions ``xy`` (n, 2), yaws (n,)."""
    half = 0.5 * np.asarray(yaw, np.float64)
    zeros = np.zeros_like(half)
    return np.ascontiguousarray(np.vstack([xy.T, np.full_like(half, z), zeros, zeros, np.sin(half), np.cos(half)]))


def quaternion_product(a: F64, b: F64) -> F64:
    """Hamilton products a * b (4, n) of quaternions (4, n) or (4, 1), xyzw rows: b's rotation first."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.vstack([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                      aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def covariance_6x6(covariance: F64) -> F64:
    """A state covariance (d, d) as 6x6 over x, y, z, roll, pitch, yaw."""
    if covariance.shape == (FULL_DIM, FULL_DIM):
        return np.array(covariance, np.float64)
    out = np.zeros((FULL_DIM, FULL_DIM))
    out[_PLANAR_BLOCK] = covariance
    return out


def state_sigma_from_covariance(covariance: F64, dim: int) -> F64:
    """Per-tangent-row standard deviations (d,) from a 6x6 (or d x d) covariance: an initial spread."""
    cov = np.asarray(covariance, np.float64)
    if cov.shape == (FULL_DIM, FULL_DIM) and dim == PLANAR_DIM:
        cov = cov[_PLANAR_BLOCK]
    return np.sqrt(np.diag(cov))
