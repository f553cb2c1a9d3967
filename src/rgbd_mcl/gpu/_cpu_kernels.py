"""The CPU side of the GPU correction: every particle's T_world_camera, composed by the filter's own
``camera_pose``, and each pair's best match cost as the CPU kernel finds it (the reference the GPU's
costs are checked against).

Composing on the CPU keeps the query points bit-identical to the CPU kernel's: a GPU's sin and cos
(planar states) come from libdevice and may differ from libm by an ulp. It is a few hundred
nanoseconds per particle, split over the CPU executor's threads like any other phase.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from rgbd_mcl.map.kernels import best_match
from rgbd_mcl.mcl.kernels import camera_pose


@nb.njit(nogil=True, cache=True)
def camera_poses(  # type: ignore[no-untyped-def]
    states, T_base_cam, out, offset, start, end
):
    """out[:, i - offset] = (R row-major, t) of particle i's T_world_camera for i in [start, end)."""
    R, t = np.empty((3, 3)), np.empty(3)
    Rb, tb = np.empty((3, 3)), np.empty(3)
    for i in range(start, end):
        camera_pose(states, i, T_base_cam, R, t, Rb, tb)
        c = i - offset
        for r in range(3):
            for q in range(3):
                out[3 * r + q, c] = R[r, q]
            out[9 + r, c] = t[r]


@nb.njit(nogil=True, cache=True)
def best_costs(arrays, states, T_base_cam, pts, hsv, inv2s2, radius, k, inv2c2, out):  # type: ignore[no-untyped-def]
    """out[i, j] = the best match cost that ``log_likelihood`` scores for particle i and point j: the same
    pose, the same query arithmetic, the same ``best_match``."""
    R, t = np.empty((3, 3)), np.empty(3)
    Rb, tb = np.empty((3, 3)), np.empty(3)
    idx, d2 = np.empty(k, np.int64), np.empty(k, np.float32)
    for i in range(out.shape[0]):
        camera_pose(states, i, T_base_cam, R, t, Rb, tb)
        for j in range(pts.shape[0]):
            x, y, z = pts[j, 0], pts[j, 1], pts[j, 2]
            out[i, j] = best_match(arrays, R[0, 0] * x + R[0, 1] * y + R[0, 2] * z + t[0],
                                   R[1, 0] * x + R[1, 1] * y + R[1, 2] * z + t[1],
                                   R[2, 0] * x + R[2, 1] * y + R[2, 2] * z + t[2], radius, k, hsv[j, 0],
                                   hsv[j, 1], hsv[j, 2], inv2s2[j], inv2c2, idx, d2)
