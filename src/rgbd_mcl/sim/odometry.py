"""Wheel odometry of a differential-drive base, simulated from ground truth with drift.

Each step's true motion is split into a rotation, a translation and a rotation (the usual odometry
motion decomposition), then corrupted the way real wheels corrupt it:

* systematic: a wheel-radius error scales every translation, a wheel-baseline error scales every
  rotation, and unequal wheel radii add a yaw drift per metre driven;
* random: zero-mean Gaussian noise per step with a standard deviation proportional to the motion.

The odometry is integrated from the true start pose, so the odometry frame starts aligned with the world.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import wrap_angle


class OdometryNoise(NamedTuple):
    """Drift parameters. With the defaults the 20 m localization route ends with about 0.8 m of position
    error, and odometry alone has an ATE (RMS position error) above 0.3 m."""

    #: translation scale error (wheel radius): measured = true * (1 + scale_translation)
    scale_translation: float = 0.015
    #: rotation scale error (baseline): measured = true * (1 + scale_rotation)
    scale_rotation: float = -0.02
    #: yaw drift per metre driven (unequal wheels), rad/m
    yaw_per_metre: float = 0.012
    #: random translation noise per metre of translation (std, m/m)
    trans_per_trans: float = 0.02
    #: random rotation noise per radian of rotation (std, rad/rad)
    rot_per_rot: float = 0.02
    #: random rotation noise per metre of translation (std, rad/m)
    rot_per_trans: float = 0.01

    def scaled(self, factor: float) -> OdometryNoise:
        """Every parameter times ``factor`` (0 gives perfect odometry)."""
        return OdometryNoise(*(factor * x for x in self))


DEFAULT_ODOMETRY_NOISE = OdometryNoise()


def relative_motion(poses: F64) -> F64:
    """Per-step motion (n-1, 3) as (rot1, trans, rot2) between consecutive planar poses (n, 3)."""
    d = np.diff(poses[:, :2], axis=0)
    trans = np.hypot(d[:, 0], d[:, 1])
    heading = np.where(trans > 1e-9, np.arctan2(d[:, 1], d[:, 0]), poses[:-1, 2])
    rot1 = wrap_angle(heading - poses[:-1, 2])
    # a base driving backwards: express as a negative translation, not a half turn
    back = np.abs(rot1) > np.pi / 2
    rot1 = np.where(back, wrap_angle(rot1 + np.pi), rot1)
    trans = np.where(back, -trans, trans)
    rot2 = wrap_angle(poses[1:, 2] - poses[:-1, 2] - rot1)
    return np.stack([rot1, trans, rot2], axis=1)


def simulate_odometry(
    poses: F64, noise: OdometryNoise | float = DEFAULT_ODOMETRY_NOISE, seed: int = 0
) -> F64:
    """Odometry poses (n, 3) x, y, yaw in the odometry frame for ground-truth planar poses (n, 3).

    ``noise`` is an OdometryNoise or a factor on the default one (0: exact odometry). The same seed and
    poses give the same odometry."""
    poses = np.asarray(poses, float)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ConfigError(f"poses: expected planar poses of shape (n, 3), got {poses.shape}")
    nz = DEFAULT_ODOMETRY_NOISE.scaled(float(noise)) if not isinstance(noise, OdometryNoise) else noise
    motion = relative_motion(poses)
    rot1, trans, rot2 = motion.T
    dist = np.abs(trans)
    rng = np.random.default_rng([seed, 0x0D0])
    e = rng.standard_normal((len(motion), 3))
    rot_sigma = nz.rot_per_rot * (np.abs(rot1) + np.abs(rot2)) / 2 + nz.rot_per_trans * dist / 2
    m_rot1 = rot1 * (1 + nz.scale_rotation) + e[:, 0] * rot_sigma
    m_trans = trans * (1 + nz.scale_translation) + e[:, 1] * nz.trans_per_trans * dist
    m_rot2 = rot2 * (1 + nz.scale_rotation) + nz.yaw_per_metre * dist + e[:, 2] * rot_sigma
    out = np.empty_like(poses)
    out[0] = poses[0]
    yaw_steps = m_rot1 + m_rot2
    heading = poses[0, 2] + np.concatenate([[0.0], np.cumsum(yaw_steps)[:-1]]) + m_rot1
    out[1:, 0] = poses[0, 0] + np.cumsum(m_trans * np.cos(heading))
    out[1:, 1] = poses[0, 1] + np.cumsum(m_trans * np.sin(heading))
    out[1:, 2] = poses[0, 2] + np.cumsum(yaw_steps)
    out[:, 2] = wrap_angle(out[:, 2])
    return out
