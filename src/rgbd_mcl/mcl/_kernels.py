"""The filter's compiled kernels: pose helpers, prediction, the paper's resampling and its noise.

Every kernel works on a particle range [start, end) and writes only that range, so any split of the
particles across threads computes the same numbers. States are (D, N) float64: planar rows x, y, yaw;
6-DOF rows x, y, z, qx, qy, qz, qw (a unit quaternion: no Euler angle, so no gimbal lock). Noise on a
6-DOF state is a translation plus a rotation vector in the particle's own frame, composed on the manifold.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from rgbd_mcl.mcl._random import normal

PLANAR_DIM = 3
FULL_ROWS = 7  # x, y, z, qx, qy, qz, qw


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
def rotation_quat(qx: float, qy: float, qz: float, qw: float, R: np.ndarray) -> None:
    """Write the rotation of the unit quaternion (qx, qy, qz, qw) into the (3, 3) buffer R."""
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    R[0, 0] = 1.0 - 2.0 * (yy + zz)
    R[0, 1] = 2.0 * (xy - wz)
    R[0, 2] = 2.0 * (xz + wy)
    R[1, 0] = 2.0 * (xy + wz)
    R[1, 1] = 1.0 - 2.0 * (xx + zz)
    R[1, 2] = 2.0 * (yz - wx)
    R[2, 0] = 2.0 * (xz - wy)
    R[2, 1] = 2.0 * (yz + wx)
    R[2, 2] = 1.0 - 2.0 * (xx + yy)


@nb.njit(inline="always", nogil=True, cache=True)
def quat_mul(
    ax: float, ay: float, az: float, aw: float, bx: float, by: float, bz: float, bw: float
) -> tuple[float, float, float, float]:
    """The Hamilton product a * b (xyzw): rotation b first, then a."""
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


@nb.njit(inline="always", nogil=True, cache=True)
def quat_exp(rx: float, ry: float, rz: float) -> tuple[float, float, float, float]:
    """The unit quaternion (xyzw) of the rotation vector (rx, ry, rz) (radians): the exponential map."""
    theta = np.sqrt(rx * rx + ry * ry + rz * rz)
    # sin(theta/2)/theta, with its Taylor series where the quotient loses precision.
    k = np.sin(0.5 * theta) / theta if theta > 1e-6 else 0.5 - theta * theta / 48.0
    return rx * k, ry * k, rz * k, np.cos(0.5 * theta)


@nb.njit(inline="always", nogil=True, cache=True)
def perturb_quat(states: np.ndarray, i: int, rx: float, ry: float, rz: float) -> None:
    """q_i <- q_i * exp(r), renormalised: a rotation r in particle i's own frame (on the manifold)."""
    nx, ny, nz, nw = quat_exp(rx, ry, rz)
    x, y, z, w = quat_mul(states[3, i], states[4, i], states[5, i], states[6, i], nx, ny, nz, nw)
    inv = 1.0 / np.sqrt(x * x + y * y + z * z + w * w)
    states[3, i], states[4, i], states[5, i], states[6, i] = x * inv, y * inv, z * inv, w * inv


@nb.njit(inline="always", nogil=True, cache=True)
def particle_pose(states: np.ndarray, i: int, R: np.ndarray, t: np.ndarray) -> None:
    """T_world_base of particle i into R (3, 3) and t (3,)."""
    if states.shape[0] == PLANAR_DIM:
        rotation_rpy(0.0, 0.0, states[2, i], R)
        t[0], t[1], t[2] = states[0, i], states[1, i], 0.0
    else:
        rotation_quat(states[3, i], states[4, i], states[5, i], states[6, i], R)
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
    states: np.ndarray, u: np.ndarray, sigma: np.ndarray, key: np.uint64, start: int, end: int
) -> None:
    """T <- T @ T_u @ exp(n) on SE(3): u = (tx, ty, tz, qx, qy, qz, qw) is T_u, n = (dx, dy, dz, rx, ry, rz)
    ~ N(0, diag(sigma^2)) a translation and a rotation vector in the base frame. No Euler angles, so no
    pose is singular."""
    R = np.empty((3, 3))
    for i in range(start, end):
        c = np.uint64(8 * i)
        # The motion's translation plus the translation noise, rotated by the particle's orientation.
        tu0 = u[0] + sigma[0] * normal(key, c)
        tu1 = u[1] + sigma[1] * normal(key, c + np.uint64(1))
        tu2 = u[2] + sigma[2] * normal(key, c + np.uint64(2))
        rotation_quat(states[3, i], states[4, i], states[5, i], states[6, i], R)
        for r in range(3):
            states[r, i] += R[r, 0] * tu0 + R[r, 1] * tu1 + R[r, 2] * tu2
        x, y, z, w = quat_mul(states[3, i], states[4, i], states[5, i], states[6, i], u[3], u[4], u[5], u[6])
        states[3, i], states[4, i], states[5, i], states[6, i] = x, y, z, w
        perturb_quat(states, i, sigma[3] * normal(key, c + np.uint64(3)), sigma[4] * normal(key, c + np.uint64(4)),
                     sigma[5] * normal(key, c + np.uint64(5)))


@nb.njit(nogil=True, cache=True)
def jitter(states: np.ndarray, sigma: np.ndarray, key: np.uint64, start: int, end: int) -> None:
    """Noise on particles [start, end): planar, N(0, sigma^2) per row (yaw wrapped); 6-DOF, N(0, sigma^2)
    on the position and a rotation vector N(0, diag(sigma[3:]^2)) in the particle's frame."""
    dim = states.shape[0]
    for i in range(start, end):
        c = np.uint64(8 * i)
        if dim == PLANAR_DIM:
            for j in range(dim):
                states[j, i] += sigma[j] * normal(key, c + np.uint64(j))
            states[2, i] = wrap(states[2, i])
        else:
            for j in range(3):
                states[j, i] += sigma[j] * normal(key, c + np.uint64(j))
            perturb_quat(states, i, sigma[3] * normal(key, c + np.uint64(3)),
                         sigma[4] * normal(key, c + np.uint64(4)), sigma[5] * normal(key, c + np.uint64(5)))


@nb.njit(nogil=True, cache=True)
def paper_gather(states, log_weights, size):
    """The paper's scheme into a new set of ``size``, before its noise: the best size - size // 2 in rank
    order, then copies of the best size // 4 in turn; returns (new states, where the copies start). Ranks
    break ties by index (a stable sort), so the set is rgbd_mcl.mcl.resampling.paper_parents' exactly; one
    compiled call where numpy's sort, concatenation and gather were five."""
    order = np.argsort(-log_weights, kind="mergesort")
    n_old = order.size
    keep = min(n_old, size - size // 2)
    quarter = min(n_old, max(1, size // 4))
    new = np.empty((states.shape[0], size))
    for j in range(size):
        src = order[j] if j < keep else order[(j - keep) % quarter]
        for r in range(states.shape[0]):
            new[r, j] = states[r, src]
    return new, keep


@nb.njit(nogil=True, cache=True)
def systematic_gather(states, weights, offset, size):
    """Systematic resampling into a new set of ``size``, before its noise: ``size`` evenly spaced pointers
    (offset + k) / size walked along the cumulative sum of ``weights`` (unnormalised, exp(log w - max),
    taken by numpy, whose exp may differ from this one's in the last bit), each parent's first copy
    before all repeated copies; returns (new states, where the repeats start). The same arithmetic as
    rgbd_mcl.mcl.resampling.systematic_parents (a sequential cumulative sum, searchsorted's "right"
    side), so the set is that one exactly; one compiled call where numpy's were several."""
    n_old = weights.size
    cdf = np.empty(n_old)
    total = 0.0
    for i in range(n_old):
        total += weights[i]
        cdf[i] = total
    last = cdf[n_old - 1]
    for i in range(n_old):
        cdf[i] /= last
    parents = np.empty(size, np.int64)
    i = 0
    for k in range(size):
        pointer = (offset + k) / size
        while i < n_old and cdf[i] <= pointer:
            i += 1
        parents[k] = min(i, n_old - 1)
    firsts = 0
    for k in range(size):
        if k == 0 or parents[k] != parents[k - 1]:
            firsts += 1
    new = np.empty((states.shape[0], size))
    first, repeat = 0, firsts
    for k in range(size):
        if k == 0 or parents[k] != parents[k - 1]:
            j, first = first, first + 1
        else:
            j, repeat = repeat, repeat + 1
        for r in range(states.shape[0]):
            new[r, j] = states[r, parents[k]]
    return new, firsts
