"""The filter's state rows and the poses they stand for.

A planar state is (x, y, yaw) of base_link in the map frame; a 6-DOF state is (x, y, z, roll, pitch,
yaw). Covariances reported outside the filter are always 6x6 over x, y, z, roll, pitch, yaw, as
nav2_amcl's ``amcl_pose`` carries them: a planar state leaves z, roll and pitch at zero.
"""

from __future__ import annotations

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.geometry import matrix_from_planar, matrix_from_xyz_rpy, planar_from_matrix, xyz_rpy_from_matrix

PLANAR_DIM, FULL_DIM = 3, 6
#: Rows of a planar state within the 6-DOF order x, y, z, roll, pitch, yaw.
PLANAR_ROWS = (0, 1, 5)


def state_from_matrix(T_map_base: F64, dim: int) -> F64:
    """A filter state (D,) from a pose (4, 4)."""
    if dim == PLANAR_DIM:
        return planar_from_matrix(T_map_base)
    xyz, rpy = xyz_rpy_from_matrix(T_map_base)
    return np.concatenate([xyz, rpy])


def matrix_from_state(state: F64) -> F64:
    """T_map_base (4, 4) of one filter state (planar or 6-DOF)."""
    if state.size == PLANAR_DIM:
        return np.asarray(matrix_from_planar(state[0], state[1], state[2]))
    return np.asarray(matrix_from_xyz_rpy(state[:3], state[3:]))


def matrices_from_states(states: F64) -> F64:
    """T_map_base (N, 4, 4) of planar (3, N) or 6-DOF (6, N) states."""
    if states.shape[0] == PLANAR_DIM:
        return np.asarray(matrix_from_planar(states[0], states[1], states[2]))
    return np.asarray(matrix_from_xyz_rpy(states[:3].T, states[3:].T))


def covariance_6x6(covariance: F64) -> F64:
    """A state covariance (D, D) as 6x6 over x, y, z, roll, pitch, yaw."""
    if covariance.shape == (FULL_DIM, FULL_DIM):
        return np.array(covariance, np.float64)
    out = np.zeros((FULL_DIM, FULL_DIM))
    rows = np.array(PLANAR_ROWS)
    out[np.ix_(rows, rows)] = covariance
    return out


def state_sigma_from_covariance(covariance: F64, dim: int) -> F64:
    """Per-row standard deviations (D,) from a 6x6 (or D x D) covariance: the spread of an initial set."""
    cov = np.asarray(covariance, np.float64)
    if cov.shape == (FULL_DIM, FULL_DIM) and dim == PLANAR_DIM:
        cov = cov[np.ix_(PLANAR_ROWS, PLANAR_ROWS)]
    return np.sqrt(np.diag(cov))
