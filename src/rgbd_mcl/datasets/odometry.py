"""Odometry derived from ground truth, drifting the way real odometry drifts: one noise model
(``OdometryNoise``) for the 6-DOF simulator of ``rgbd-mcl odometry simulate`` and the simulated
apartment's differential-drive wheels.

6-DOF (``simulate_odometry``): each step's true motion u_t = T_{t-1}^-1 T_t (in the previous base frame), as a translation d (metres)
and a rotation vector phi (radians), is corrupted the way odometry drifts:

* systematic: every translation is scaled by ``1 + scale_translation`` and every rotation by
  ``1 + scale_rotation``; a rotation of ``drift_rad_per_m`` radians per metre travelled about
  ``drift_axis`` (base frame) is added, the slow heading drift of wheels or visual odometry;
* random, per step and per axis: Gaussian translation noise with standard deviation
  ``trans_m_per_m |d| + trans_m_per_rad |phi|`` and rotation noise ``rot_rad_per_rad |phi| + rot_rad_per_m |d|``,
  so a standing base gets no noise.

The noisy steps are chained from the first true pose, so the odometry frame starts aligned with the
world: T_odom_base_0 = T_world_base_0.

Wheels (``simulate_wheel_odometry``): each planar step is split into a rotation, a translation and a
rotation (the usual odometry motion decomposition); a wheel-radius error scales every translation, a
baseline error every rotation, unequal wheel radii add ``drift_rad_per_m`` of yaw per metre driven,
and zero-mean Gaussian noise proportional to the motion is added per step (``trans_m_per_rad`` and
``drift_axis`` do not apply: wheels turn about z).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.errors import ConfigError, DatasetError
from rgbd_mcl.geometry import invert, wrap_angle
from rgbd_mcl.trajectory import Trajectory

_STREAM = 0x0D6


class OdometryNoise(NamedTuple):
    """Odometry error parameters (see the module docstring); lengths in metres, angles in radians."""

    #: systematic translation scale error: measured = true * (1 + scale_translation)
    scale_translation: float = 0.03
    #: systematic rotation scale error: measured = true * (1 + scale_rotation)
    scale_rotation: float = 0.0
    #: systematic rotation per metre travelled about ``drift_axis``, rad/m
    drift_rad_per_m: float = 0.02
    #: axis of the drift rotation in the base frame (normalised); z is up for a ground robot's base,
    #: -y for an optical camera frame held upright
    drift_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    #: random translation noise per metre travelled (std, m/m)
    trans_m_per_m: float = 0.05
    #: random translation noise per radian turned (std, m/rad)
    trans_m_per_rad: float = 0.01
    #: random rotation noise per radian turned (std, rad/rad)
    rot_rad_per_rad: float = 0.05
    #: random rotation noise per metre travelled (std, rad/m)
    rot_rad_per_m: float = 0.02

    def scaled(self, factor: float) -> OdometryNoise:
        """Every magnitude times ``factor`` (0 gives exact odometry); the drift axis is kept."""
        return self._replace(**{k: factor * v for k, v in self._asdict().items() if k != "drift_axis"})


DEFAULT_ODOMETRY_NOISE = OdometryNoise()
#: Largest magnitude a scale error (a fraction) or a noise per metre or radian may have: beyond it the
#: "odometry" is not odometry any more (a scale of 12 is 1200 % too long).
MAX_FRACTION = 1.0


def check_noise(noise: OdometryNoise) -> None:
    """Raise ConfigError naming the field whose value is not finite, a negative standard deviation, or a
    fraction / per-unit magnitude beyond MAX_FRACTION."""
    for name, value in noise._asdict().items():
        if name == "drift_axis":
            continue
        if not math.isfinite(value):
            raise ConfigError(f"odometry noise {name}: expected a finite number, got {value}")
        if name.startswith("scale_") and not -MAX_FRACTION < value < MAX_FRACTION:
            raise ConfigError(f"odometry noise {name}: expected a fraction in (-1, 1) (0.03: 3 % too long), "
                              f"got {value}")
        if not name.startswith("scale_") and name != "drift_rad_per_m" and not 0 <= value <= MAX_FRACTION:
            raise ConfigError(f"odometry noise {name}: expected a standard deviation >= 0 and at most 1, got {value}")
        if name == "drift_rad_per_m" and abs(value) > MAX_FRACTION:
            raise ConfigError(f"odometry noise {name}: expected at most 1 rad/m in magnitude, got {value}")


def simulate_odometry(
    groundtruth: Trajectory, noise: OdometryNoise = DEFAULT_ODOMETRY_NOISE, seed: int = 0
) -> Trajectory:
    """Odometry T_odom_base (n, 4, 4) at the ground truth's timestamps, drifting as ``noise`` says.

    The same trajectory, noise and seed always give the same odometry.
    """
    from scipy.spatial.transform import Rotation  # here: the CLI reads the defaults above at start-up

    axis = np.asarray(noise.drift_axis, np.float64)
    if axis.shape != (3,) or not np.isfinite(axis).all() or not axis.any():
        raise ConfigError(f"drift_axis: expected a non-zero 3-vector, got {noise.drift_axis!r}")
    check_noise(noise)
    axis = axis / np.abs(axis).max()  # first: the norm of (1e300, 1e300, 0) overflows, of 1e-320 underflows
    axis = axis / np.linalg.norm(axis)
    T = groundtruth.poses
    n = len(groundtruth)
    if n == 0:
        return groundtruth
    with np.errstate(over="ignore", invalid="ignore"):  # steps of 1e300 m: refused below
        steps = invert(T[:-1]) @ T[1:]  # (n-1, 4, 4) motion in the previous base frame
        d = steps[:, :3, 3]
        phi = Rotation.from_matrix(steps[:, :3, :3]).as_rotvec()
        dist = np.linalg.norm(d, axis=1)[:, None]
        angle = np.linalg.norm(phi, axis=1)[:, None]
        rng = np.random.default_rng([seed, _STREAM])
        e_t = rng.standard_normal(d.shape)
        e_r = rng.standard_normal(phi.shape)
        d_meas = d * (1.0 + noise.scale_translation) + e_t * (
            noise.trans_m_per_m * dist + noise.trans_m_per_rad * angle
        )
        phi_meas = (
            phi * (1.0 + noise.scale_rotation)
            + noise.drift_rad_per_m * dist * axis
            + e_r * (noise.rot_rad_per_rad * angle + noise.rot_rad_per_m * dist)
        )
        measured = np.zeros_like(steps)
        measured[:, :3, :3] = Rotation.from_rotvec(phi_meas).as_matrix()
        measured[:, :3, 3] = d_meas
        measured[:, 3, 3] = 1.0
        out = np.empty_like(T)
        out[0] = T[0]
        for i in range(1, n):
            out[i] = out[i - 1] @ measured[i - 1]
    if not np.isfinite(out).all():  # steps of 1e300 m: the noise on them overflows
        raise DatasetError(f"ground truth: steps of up to {float(np.abs(d).max()):.3g} m overflow the simulated "
                           "odometry; expected a trajectory in metres")
    # re-orthonormalise: a long chain of float products slowly leaves SO(3), which Trajectory rejects
    out[:, :3, :3] = Rotation.from_matrix(out[:, :3, :3]).as_matrix()
    return Trajectory(groundtruth.timestamps, out)


#: The simulated apartment's wheels: with these the 20 m localization route ends about 0.8 m off and
#: odometry alone has an ATE (RMS position error) above 0.3 m.
DEFAULT_WHEEL_NOISE = OdometryNoise(scale_translation=0.015, scale_rotation=-0.02, drift_rad_per_m=0.012,
                                    trans_m_per_m=0.02, trans_m_per_rad=0.0, rot_rad_per_rad=0.02,
                                    rot_rad_per_m=0.01)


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


class WheelSlip(NamedTuple):
    """Bursts of wheel slip, on top of the random noise: a differential drive's encoders over-read while
    its wheels skid in a fast turn (the yaw they report is ``turn_scale`` too large) and while a caster
    rides over a doorway threshold (the wheels spin: the distance is ``threshold_scale`` too long, and the
    bump kicks the heading by ``threshold_yaw`` radians, its sign drawn). A turn step faster than
    ``turn_rate`` rad per step starts a burst with probability ``turn_probability``; a burst lasts
    ``burst_steps`` steps."""

    turn_rate: float = 0.04
    turn_probability: float = 0.05
    turn_scale: float = 0.3
    threshold_scale: float = 0.6
    threshold_yaw: float = 0.03
    threshold_radius: float = 0.3
    burst_steps: int = 5


def slip_bursts(poses: F64, slip: WheelSlip, thresholds: F64, rng: np.random.Generator) -> tuple[F64, F64, F64]:
    """Per step (n - 1,): the translation over-read, the yaw over-read (fractions) and the heading kick
    (rad) of ``slip`` along planar ``poses`` (n, 3) past doorway ``thresholds`` (k, 2)."""
    n = len(poses) - 1
    trans, yaw, kick = np.zeros(n), np.zeros(n), np.zeros(n)
    turn = np.abs(wrap_angle(np.diff(poses[:, 2])))
    near = np.zeros(n, bool)
    if len(thresholds):
        d = np.linalg.norm(poses[1:, None, :2] - np.asarray(thresholds, float)[None, :, :2], axis=2)
        near = (d < slip.threshold_radius).any(axis=1)
    i = 0
    while i < n:
        if near[i]:  # the whole crossing slips, then the wheels grip again
            j = i
            while j < n and near[j]:
                j += 1
            trans[i:j] = slip.threshold_scale
            kick[i] = slip.threshold_yaw * rng.choice([-1.0, 1.0])
            i = j
        elif turn[i] > slip.turn_rate and rng.random() < slip.turn_probability:
            yaw[i : i + slip.burst_steps] = slip.turn_scale
            i += slip.burst_steps
        else:
            i += 1
    return trans, yaw, kick


def simulate_wheel_odometry(
    poses: F64, noise: OdometryNoise | float = DEFAULT_WHEEL_NOISE, seed: int = 0,
    slip: WheelSlip | None = None, thresholds: F64 | None = None,
) -> F64:
    """Odometry poses (n, 3) x, y, yaw in the odometry frame for ground-truth planar poses (n, 3).

    ``noise`` is an OdometryNoise or a factor on DEFAULT_WHEEL_NOISE (0: exact odometry); ``slip`` adds
    bursts of wheel slip on fast turns and at doorway ``thresholds`` (k, 2). The same seed and poses give
    the same odometry."""
    poses = np.asarray(poses, float)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ConfigError(f"poses: expected planar poses of shape (n, 3), got {poses.shape}")
    nz = DEFAULT_WHEEL_NOISE.scaled(float(noise)) if not isinstance(noise, OdometryNoise) else noise
    check_noise(nz)
    motion = relative_motion(poses)
    rot1, trans, rot2 = motion.T
    dist = np.abs(trans)
    rng = np.random.default_rng([seed, 0x0D0])
    e = rng.standard_normal((len(motion), 3))
    rot_sigma = nz.rot_rad_per_rad * (np.abs(rot1) + np.abs(rot2)) / 2 + nz.rot_rad_per_m * dist / 2
    over_trans, over_yaw, kick = np.zeros(len(motion)), np.zeros(len(motion)), np.zeros(len(motion))
    if slip is not None:
        doors = np.zeros((0, 2)) if thresholds is None else thresholds
        over_trans, over_yaw, kick = slip_bursts(poses, slip, doors, np.random.default_rng([seed, 0x511]))
    m_rot1 = rot1 * (1 + nz.scale_rotation + over_yaw) + e[:, 0] * rot_sigma
    m_trans = trans * (1 + nz.scale_translation + over_trans) + e[:, 1] * nz.trans_m_per_m * dist
    m_rot2 = rot2 * (1 + nz.scale_rotation + over_yaw) + nz.drift_rad_per_m * dist + e[:, 2] * rot_sigma + kick
    out = np.empty_like(poses)
    out[0] = poses[0]
    yaw_steps = m_rot1 + m_rot2
    heading = poses[0, 2] + np.concatenate([[0.0], np.cumsum(yaw_steps)[:-1]]) + m_rot1
    out[1:, 0] = poses[0, 0] + np.cumsum(m_trans * np.cos(heading))
    out[1:, 1] = poses[0, 1] + np.cumsum(m_trans * np.sin(heading))
    out[1:, 2] = poses[0, 2] + np.cumsum(yaw_steps)
    out[:, 2] = wrap_angle(out[:, 2])
    return out
