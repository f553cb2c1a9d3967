# mypy: ignore-errors
# (numba kernels: typed by numba at compile time; rgbd_mcl.mcl.estimation is the typed API)
"""The estimate as a compiled phase: one call per iteration.

Written in numpy they cost more than a whole approximate correction (0.2 ms for the estimate of 200
particles, 4 ms for 10,000, mostly small-array overhead), so they are loops here. The estimate sums in
particle order; tests/mcl/reference_estimate.py is the numpy statement it is checked against (equal to
rounding).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from rgbd_mcl.mcl._kernels import PLANAR_DIM, wrap

_SMALL_ANGLE = 1e-3  # below it, the rotation vector's scale angle / sin(angle / 2) by its Taylor series


@nb.njit(inline="always", nogil=True, cache=True)
def _wrap(a):
    """``wrap`` without its float modulo (~20 ns) for the angles already in [-pi, pi): offsets of a
    cluster are, and the mean shift takes thousands per iteration."""
    return a if -np.pi <= a < np.pi else wrap(a)


@nb.njit(nogil=True, cache=True)
def normalised(log_weights):
    """exp(lw - max lw), normalised to sum 1."""
    w = np.exp(log_weights - np.max(log_weights))
    return w / np.sum(w)


@nb.njit(inline="always", nogil=True, cache=True)
def relative_rotvec(c, states, i, out):
    """Rotation vector of q_c^-1 q_i (the particle seen from the centre's frame) into out (3,); returns
    its norm, the geodesic angle. Quaternions need not be unit: both are normalised."""
    cn = 1.0 / np.sqrt(c[3] * c[3] + c[4] * c[4] + c[5] * c[5] + c[6] * c[6])
    ax, ay, az, aw = -c[3] * cn, -c[4] * cn, -c[5] * cn, c[6] * cn
    bx, by, bz, bw = states[3, i], states[4, i], states[5, i], states[6, i]
    bn = 1.0 / np.sqrt(bx * bx + by * by + bz * bz + bw * bw)
    bx, by, bz, bw = bx * bn, by * bn, bz * bn, bw * bn
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    w = aw * bw - ax * bx - ay * by - az * bz
    if w < 0.0:  # the shorter way round: angle in [0, pi]
        x, y, z, w = -x, -y, -z, -w
    s = np.sqrt(x * x + y * y + z * z)
    angle = 2.0 * np.arctan2(s, w)
    if angle < _SMALL_ANGLE:
        scale = 2.0 + angle * angle / 12.0 + 7.0 * angle**4 / 2880.0
    else:
        scale = angle / np.sin(0.5 * angle)
    out[0], out[1], out[2] = x * scale, y * scale, z * scale
    return angle


@nb.njit(nogil=True, cache=True)
def _members(states, centre, radius, angle, near, rv):
    """near[i] = particle i lies within ``radius`` (position) and ``angle`` (yaw, or whole rotation) of
    ``centre``; returns (how many do, whether that differs from what ``near`` held)."""
    planar = states.shape[0] == PLANAR_DIM
    r2 = radius * radius
    count, changed = 0, False
    for i in range(states.shape[1]):
        dx, dy = states[0, i] - centre[0], states[1, i] - centre[1]
        if planar:  # no short-circuit: one unpredictable branch fewer
            inside = (dx * dx + dy * dy < r2) & (abs(_wrap(states[2, i] - centre[2])) < angle)
        else:
            dz = states[2, i] - centre[2]
            inside = dx * dx + dy * dy + dz * dz < r2
            inside = inside and relative_rotvec(centre, states, i, rv) < angle
        changed |= inside != near[i]
        near[i] = inside
        count += inside
    return count, changed


@nb.njit(nogil=True, cache=True)
def _mean(states, w, members, reference):
    """Weighted mean of the member states: yaw as offsets from ``reference``; quaternions by the principal
    eigenvector of sum w q q^T, signed like ``reference``'s."""
    rows = states.shape[0]
    mean = np.zeros(rows)
    total = 0.0
    if rows == PLANAR_DIM:
        for i in range(states.shape[1]):
            if members[i]:
                wi = w[i]
                total += wi
                mean[0] += wi * states[0, i]
                mean[1] += wi * states[1, i]
                mean[2] += wi * (reference[2] + _wrap(states[2, i] - reference[2]))
        mean /= total
        mean[2] = wrap(mean[2])
        return mean
    M = np.zeros((4, 4))
    for i in range(states.shape[1]):
        if members[i]:
            wi = w[i]
            total += wi
            for r in range(3):
                mean[r] += wi * states[r, i]
            for a in range(4):
                for b in range(4):
                    M[a, b] += wi * states[3 + a, i] * states[3 + b, i]
    mean[:3] /= total
    _, vectors = np.linalg.eigh(M)  # no need to divide M by the total: same eigenvectors
    q = vectors[:, 3]
    sign = 1.0 if q[0] * reference[3] + q[1] * reference[4] + q[2] * reference[5] + q[3] * reference[6] >= 0 else -1.0
    norm = np.sqrt(np.sum(q * q))
    for a in range(4):
        mean[3 + a] = sign * q[a] / norm
    return mean


@nb.njit(nogil=True, cache=True)
def estimate(states, log_weights, radius, angle, rounds):
    """(centre (D,), covariance (d, d), cluster weight): mean shift from the most likely particle, then
    the weighted covariance of the cluster's tangent offsets (see rgbd_mcl.mcl.estimation.estimate)."""
    n = states.shape[1]
    planar = states.shape[0] == PLANAR_DIM
    w = normalised(log_weights)
    centre = states[:, np.argmax(w)].copy()
    members = np.ones(n, np.bool_)
    near = np.ones(n, np.bool_)
    rv = np.empty(3)
    for r in range(rounds):
        count, changed = _members(states, centre, radius, angle, near, rv)
        if count == 0:
            break
        if r > 0 and not changed:
            break  # the same cluster again: its mean is the centre already
        members[:] = near
        centre = _mean(states, w, members, centre)
    dim = 3 if planar else 6
    cov = np.zeros((dim, dim))
    diff = np.empty(dim)
    total = 0.0
    for i in range(n):
        if not members[i]:
            continue
        wi = w[i]
        total += wi
        for r in range(3):
            diff[r] = states[r, i] - centre[r]
        if planar:
            diff[2] = _wrap(diff[2])
        else:
            relative_rotvec(centre, states, i, rv)
            diff[3], diff[4], diff[5] = rv[0], rv[1], rv[2]
        for a in range(dim):
            for b in range(a, dim):
                cov[a, b] += wi * diff[a] * diff[b]
    for a in range(dim):
        for b in range(a, dim):
            cov[a, b] /= max(total, 1e-300)
            cov[b, a] = cov[a, b]
    return centre, cov, total
