"""Simulated 6-DOF odometry from a ground-truth trajectory: an evaluation aid for datasets without any.

Each step's true motion u_t = T_{t-1}^-1 T_t (in the previous base frame), as a translation d (metres)
and a rotation vector phi (radians), is corrupted the way odometry drifts:

* systematic: every translation is scaled by ``1 + scale_translation`` and every rotation by
  ``1 + scale_rotation``; a rotation of ``drift_per_m`` radians per metre travelled about
  ``drift_axis`` (base frame) is added, the slow heading drift of wheels or visual odometry;
* random, per step and per axis: Gaussian translation noise with standard deviation
  ``trans_per_m |d| + trans_per_rad |phi|`` and rotation noise ``rot_per_rad |phi| + rot_per_m |d|``,
  so a standing base gets no noise.

The noisy steps are chained from the first true pose, so the odometry frame starts aligned with the
world: T_odom_base_0 = T_world_base_0. The planar wheel model of the simulator is rgbd_mcl.sim.odometry.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import invert
from rgbd_mcl.trajectory import Trajectory

_STREAM = 0x0D6


class DriftNoise(NamedTuple):
    """Odometry error parameters (see the module docstring); lengths in metres, angles in radians."""

    #: systematic translation scale error: measured = true * (1 + scale_translation)
    scale_translation: float = 0.03
    #: systematic rotation scale error: measured = true * (1 + scale_rotation)
    scale_rotation: float = 0.0
    #: systematic rotation per metre travelled about ``drift_axis``, rad/m
    drift_per_m: float = 0.02
    #: axis of the drift rotation in the base frame (normalised); z is up for a ground robot's base,
    #: -y for an optical camera frame held upright
    drift_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    #: random translation noise per metre travelled (std, m/m)
    trans_per_m: float = 0.05
    #: random translation noise per radian turned (std, m/rad)
    trans_per_rad: float = 0.01
    #: random rotation noise per radian turned (std, rad/rad)
    rot_per_rad: float = 0.05
    #: random rotation noise per metre travelled (std, rad/m)
    rot_per_m: float = 0.02

    def scaled(self, factor: float) -> DriftNoise:
        """Every magnitude times ``factor`` (0 gives exact odometry); the drift axis is kept."""
        return self._replace(**{k: factor * v for k, v in self._asdict().items() if k != "drift_axis"})


DEFAULT_DRIFT = DriftNoise()


def simulate_odometry_from_groundtruth(
    groundtruth: Trajectory, noise: DriftNoise = DEFAULT_DRIFT, seed: int = 0
) -> Trajectory:
    """Odometry T_odom_base (n, 4, 4) at the ground truth's timestamps, drifting as ``noise`` says.

    The same trajectory, noise and seed always give the same odometry.
    """
    axis = np.asarray(noise.drift_axis, np.float64)
    if axis.shape != (3,) or not np.isfinite(axis).all() or np.linalg.norm(axis) == 0:
        raise ConfigError(f"drift_axis: expected a non-zero 3-vector, got {noise.drift_axis!r}")
    values = [v for k, v in noise._asdict().items() if k != "drift_axis"]
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"odometry noise: expected finite parameters, got {noise}")
    if min(noise.trans_per_m, noise.trans_per_rad, noise.rot_per_rad, noise.rot_per_m) < 0:
        raise ConfigError(f"odometry noise: standard deviations must be >= 0, got {noise}")
    axis = axis / np.linalg.norm(axis)
    T = groundtruth.poses
    n = len(groundtruth)
    if n == 0:
        return groundtruth
    steps = invert(T[:-1]) @ T[1:]  # (n-1, 4, 4) motion in the previous base frame
    d = steps[:, :3, 3]
    phi = Rotation.from_matrix(steps[:, :3, :3]).as_rotvec()
    dist = np.linalg.norm(d, axis=1)[:, None]
    angle = np.linalg.norm(phi, axis=1)[:, None]
    rng = np.random.default_rng([seed, _STREAM])
    e_t = rng.standard_normal(d.shape)
    e_r = rng.standard_normal(phi.shape)
    d_meas = d * (1.0 + noise.scale_translation) + e_t * (
        noise.trans_per_m * dist + noise.trans_per_rad * angle
    )
    phi_meas = (
        phi * (1.0 + noise.scale_rotation)
        + noise.drift_per_m * dist * axis
        + e_r * (noise.rot_per_rad * angle + noise.rot_per_m * dist)
    )
    measured = np.zeros_like(steps)
    measured[:, :3, :3] = Rotation.from_rotvec(phi_meas).as_matrix()
    measured[:, :3, 3] = d_meas
    measured[:, 3, 3] = 1.0
    out = np.empty_like(T)
    out[0] = T[0]
    for i in range(1, n):
        out[i] = out[i - 1] @ measured[i - 1]
    # re-orthonormalise: a long chain of float products slowly leaves SO(3), which Trajectory rejects
    out[:, :3, :3] = Rotation.from_matrix(out[:, :3, :3]).as_matrix()
    return Trajectory(groundtruth.timestamps, out)
