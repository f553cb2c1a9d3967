"""Poses and transforms (SE(2) and SE(3)), vectorised and named by frames.

Conventions: ``T_a_b`` is a (4, 4) homogeneous matrix that maps points in frame ``b`` to frame ``a``;
batched transforms have shape (n, 4, 4). Quaternions are ordered ``xyzw`` (as TUM and ROS write them).
Euler angles are roll, pitch, yaw with ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``. Units: metres, radians.
Camera frames are optical frames: x right, y down, z forward.
"""

from __future__ import annotations

import numpy as np

from rgbd_mcl._types import F64

#: Rotation from a camera optical frame to a body frame with x forward, y left, z up.
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def wrap_angle(angle: F64 | float) -> F64:
    """Angles wrapped to [-pi, pi)."""
    return np.asarray((np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def matrix_from_planar(x: F64 | float, y: F64 | float, yaw: F64 | float) -> F64:
    """T_world_base of shape (n, 4, 4) (or (4, 4) for scalars) from planar poses."""
    x, y, yaw = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(yaw, float))
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.zeros(x.shape + (4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 3] = c, -s, x
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 3] = s, c, y
    T[..., 2, 2] = T[..., 3, 3] = 1.0
    return T


def planar_from_matrix(T: F64) -> F64:
    """(x, y, yaw) of shape (..., 3) from transforms of shape (..., 4, 4); z, roll and pitch are dropped."""
    T = np.asarray(T, float)
    yaw = np.arctan2(T[..., 1, 0], T[..., 0, 0])
    if T.ndim == 2:  # one transform, as every filter step's odometry: np.stack costs more than the rest
        return np.array([T[0, 3], T[1, 3], yaw])
    return np.stack([T[..., 0, 3], T[..., 1, 3], yaw], axis=-1)


def matrix_from_xyz_rpy(xyz: F64, rpy: F64) -> F64:
    """Transforms (..., 4, 4) from translations (..., 3) and roll, pitch, yaw (..., 3)."""
    xyz, rpy = np.asarray(xyz, float), np.asarray(rpy, float)
    shape = np.broadcast_shapes(xyz.shape, rpy.shape)[:-1]
    T = np.zeros(shape + (4, 4))
    from scipy.spatial.transform import Rotation  # lazily: scipy.spatial is slow to import
    R = Rotation.from_euler("ZYX", rpy.reshape(-1, 3)[:, ::-1]).as_matrix()
    T[..., :3, :3] = R.reshape(shape + (3, 3))
    T[..., :3, 3] = xyz
    T[..., 3, 3] = 1.0
    return T


def xyz_rpy_from_matrix(T: F64) -> tuple[F64, F64]:
    """Translations (..., 3) and roll, pitch, yaw (..., 3) from transforms (..., 4, 4)."""
    T = np.asarray(T, float)
    shape = T.shape[:-2]
    from scipy.spatial.transform import Rotation  # lazily: scipy.spatial is slow to import
    ypr = Rotation.from_matrix(T[..., :3, :3].reshape(-1, 3, 3)).as_euler("ZYX")
    return T[..., :3, 3].copy(), ypr[:, ::-1].reshape(shape + (3,))


def matrix_from_xyz_quat(xyz: F64, quat_xyzw: F64) -> F64:
    """Transforms (..., 4, 4) from translations (..., 3) and unit quaternions (..., 4), xyzw order."""
    xyz, q = np.asarray(xyz, float), np.asarray(quat_xyzw, float)
    shape = xyz.shape[:-1]
    T = np.zeros(shape + (4, 4))
    from scipy.spatial.transform import Rotation  # lazily: scipy.spatial is slow to import
    T[..., :3, :3] = Rotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(shape + (3, 3))
    T[..., :3, 3] = xyz
    T[..., 3, 3] = 1.0
    return T


def xyz_quat_from_matrix(T: F64) -> tuple[F64, F64]:
    """Translations (..., 3) and quaternions (..., 4), xyzw order with w >= 0, from transforms."""
    T = np.asarray(T, float)
    shape = T.shape[:-2]
    from scipy.spatial.transform import Rotation  # lazily: scipy.spatial is slow to import
    q = Rotation.from_matrix(T[..., :3, :3].reshape(-1, 3, 3)).as_quat()
    q[q[:, 3] < 0] *= -1.0
    return T[..., :3, 3].copy(), q.reshape(shape + (4,))


def is_rigid(T: F64, atol: float = 1e-4) -> bool:
    """Whether T (4, 4) is a finite rigid transform: an orthonormal rotation of determinant +1 (to ``atol``)
    and a last row 0 0 0 1. The rotation's entries are bounded first, so no product below can overflow."""
    T = np.asarray(T, np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        return False
    R = T[:3, :3]
    return bool(np.abs(R).max() <= 1.0 + atol
                and np.allclose(T[3], (0, 0, 0, 1)) and np.allclose(R @ R.T, np.eye(3), atol=atol)
                and np.linalg.det(R) > 0)


def invert(T: F64) -> F64:
    """Inverse of rigid transforms (..., 4, 4), using R^T rather than a general inverse."""
    T = np.asarray(T, float)
    out = np.zeros_like(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def transform_points(T_a_b: F64, points_b: F64) -> F64:
    """Points (n, 3) in frame b mapped to frame a by one transform (4, 4)."""
    T = np.asarray(T_a_b, float)
    # A contiguous copy of R^T keeps the product on BLAS's fast path (the transposed view falls off it).
    return np.asarray(points_b, float) @ np.ascontiguousarray(T[:3, :3].T) + T[:3, 3]


def camera_mount(height: float, tilt_deg: float, forward: float = 0.0) -> F64:
    """T_base_camera for an optical camera looking along the base's +x, ``tilt_deg`` below horizontal."""
    tilt = np.deg2rad(tilt_deg)
    c, s = np.cos(tilt), np.sin(tilt)
    R_pitch = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    T = np.eye(4)
    T[:3, :3] = R_pitch @ R_BODY_OPTICAL
    T[:3, 3] = (forward, 0.0, height)
    return T
