"""The filter's compiled kernels: pose helpers, prediction and resampling noise.

Every kernel works on a particle range [start, end) and writes only that range, so any split of the
particles across threads computes the same numbers. States are (D, N) float64: planar rows x, y, yaw;
6-DOF rows x, y, z, roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from rgbd_mcl.mcl._random import normal

PLANAR_DIM = 3
FULL_DIM = 6


@nb.njit(inline="always", nogil=True, cache=True)
def wrap(a: float) -> float:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@nb.njit(inline="always", nogil=True, cache=True)
def rotation_rpy(roll: float, pitch: float, yaw: float, R: np.ndarray) -> None:
    """Write Rz(yaw) Ry(pitch) Rx(roll) into the (3, 3) buffer R."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    R[0, 0] = cy * cp
    R[0, 1] = cy * sp * sr - sy * cr
    R[0, 2] = cy * sp * cr + sy * sr
    R[1, 0] = sy * cp
    R[1, 1] = sy * sp * sr + cy * cr
    R[1, 2] = sy * sp * cr - cy * sr
    R[2, 0] = -sp
    R[2, 1] = cp * sr
    R[2, 2] = cp * cr


@nb.njit(inline="always", nogil=True, cache=True)
def rpy_from_rotation(R: np.ndarray) -> tuple[float, float, float]:
    pitch = np.arcsin(min(1.0, max(-1.0, -R[2, 0])))
    return np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])


@nb.njit(inline="always", nogil=True, cache=True)
def particle_pose(states: np.ndarray, i: int, R: np.ndarray, t: np.ndarray) -> None:
    """T_world_base of particle i into R (3, 3) and t (3,)."""
    if states.shape[0] == PLANAR_DIM:
        rotation_rpy(0.0, 0.0, states[2, i], R)
        t[0], t[1], t[2] = states[0, i], states[1, i], 0.0
    else:
        rotation_rpy(states[3, i], states[4, i], states[5, i], R)
        t[0], t[1], t[2] = states[0, i], states[1, i], states[2, i]


@nb.njit(inline="always", nogil=True, cache=True)
def camera_pose(
    states: np.ndarray, i: int, T_base_cam: np.ndarray, R: np.ndarray, t: np.ndarray, Rb: np.ndarray,
    tb: np.ndarray,
) -> None:
    """T_world_camera = T_world_base(i) @ T_base_cam into R (3, 3), t (3,); Rb, tb are scratch."""
    particle_pose(states, i, Rb, tb)
    for r in range(3):
        for c in range(3):
            R[r, c] = Rb[r, 0] * T_base_cam[0, c] + Rb[r, 1] * T_base_cam[1, c] + Rb[r, 2] * T_base_cam[2, c]
        t[r] = Rb[r, 0] * T_base_cam[0, 3] + Rb[r, 1] * T_base_cam[1, 3] + Rb[r, 2] * T_base_cam[2, 3] + tb[r]


@nb.njit(nogil=True, cache=True)
def predict_planar(
    states: np.ndarray, u: np.ndarray, sigma: np.ndarray, key: np.uint64, start: int, end: int
) -> None:
    """s <- s (+) (u + n): u = (dx, dy, dyaw) in the base frame, n ~ N(0, diag(sigma^2))."""
    for i in range(start, end):
        c = np.uint64(4 * i)
        dx = u[0] + sigma[0] * normal(key, c)
        dy = u[1] + sigma[1] * normal(key, c + np.uint64(1))
        dth = u[2] + sigma[2] * normal(key, c + np.uint64(2))
        cy, sy = np.cos(states[2, i]), np.sin(states[2, i])
        states[0, i] += cy * dx - sy * dy
        states[1, i] += sy * dx + cy * dy
        states[2, i] = wrap(states[2, i] + dth)


@nb.njit(nogil=True, cache=True)
def predict_full(
    states: np.ndarray, T_u: np.ndarray, sigma: np.ndarray, key: np.uint64, start: int, end: int
) -> None:
    """T <- T @ T_u @ exp(n): n = (dx, dy, dz, droll, dpitch, dyaw) ~ N(0, diag(sigma^2)) in the base frame."""
    R = np.empty((3, 3))
    Rn = np.empty((3, 3))
    Ru = np.ascontiguousarray(T_u[:3, :3])
    for i in range(start, end):
        c = np.uint64(8 * i)
        n = np.empty(6)
        for j in range(6):
            n[j] = sigma[j] * normal(key, c + np.uint64(j))
        rotation_rpy(states[3, i], states[4, i], states[5, i], R)
        rotation_rpy(n[3], n[4], n[5], Rn)
        # The motion's translation plus the translation noise, rotated by the particle's orientation.
        tu0 = T_u[0, 3] + n[0]
        tu1 = T_u[1, 3] + n[1]
        tu2 = T_u[2, 3] + n[2]
        for r in range(3):
            states[r, i] += R[r, 0] * tu0 + R[r, 1] * tu1 + R[r, 2] * tu2
        Rnew = R @ (Ru @ Rn)
        roll, pitch, yaw = rpy_from_rotation(Rnew)
        states[3, i], states[4, i], states[5, i] = roll, pitch, yaw


@nb.njit(nogil=True, cache=True)
def jitter(states: np.ndarray, sigma: np.ndarray, key: np.uint64, start: int, end: int) -> None:
    """Add N(0, sigma^2) to each state component of particles [start, end) (angles wrapped)."""
    dim = states.shape[0]
    for i in range(start, end):
        c = np.uint64(8 * i)
        for j in range(dim):
            states[j, i] += sigma[j] * normal(key, c + np.uint64(j))
        for j in range(dim - 1 if dim == PLANAR_DIM else 3, dim):
            states[j, i] = wrap(states[j, i])
