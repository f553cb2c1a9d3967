"""Odometry motion model: the paper's prediction s_t = s_{t-1} * u_t with Gaussian noise, eq. (5)-(6).

The noise is proportional to the motion (Thrun et al., Probabilistic Robotics, sec. 5.4): translation
noise grows with distance travelled and with rotation, rotation noise with rotation and distance, plus a
small floor so a standing robot's particles keep some diversity. The floors (with the resampling's) are
what makes the simulator's covariance too wide (benchmarks/bench_covariance.py), yet they stay: four times
smaller, a 6-DOF set loses the diversity to follow odometry that turns too much (tests/mcl/test_state.py).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl._validate import check_field_types, check_range
from rgbd_mcl.geometry import invert, planar_from_matrix, xyz_quat_from_matrix
from rgbd_mcl.mcl import _kernels
from rgbd_mcl.mcl.executor import KernelCall

#: Largest noise per metre or radian of motion (nav2_amcl's alphas are a few hundredths) ...
MAX_SLOPE = 10.0
#: ... and per step (m, rad): wider, no odometry is being followed at all.
MAX_FLOOR = 1.0


@dataclass(frozen=True)
class MotionNoise:
    """Standard deviations per step: ``trans_per_m`` metres per metre travelled, ``trans_per_rad`` metres
    per radian turned, ``rot_per_rad`` radians per radian, ``rot_per_m`` radians per metre; floors in
    metres and radians. The 6-DOF state gets the same translation noise on all three axes: its base may be
    a hand-held camera, whose forward axis is its optical z."""

    trans_per_m: float = 0.05
    trans_per_rad: float = 0.01
    rot_per_rad: float = 0.05
    rot_per_m: float = 0.02
    trans_floor: float = 0.003
    rot_floor: float = 0.002

    def __post_init__(self) -> None:
        check_field_types(self, "motion")
        for f in fields(self):
            top = MAX_FLOOR if f.name.endswith("_floor") else MAX_SLOPE
            check_range(f"motion.{f.name}", getattr(self, f.name), 0.0, top)

    def scaled(self, factor: float) -> MotionNoise:
        """Every standard deviation times ``factor`` (calibrate's fit to the odometry's step errors)."""
        return replace(self, **{f.name: getattr(self, f.name) * factor for f in fields(self)})

    def planar_sigma(self, u: F64) -> F64:
        """(sigma_x, sigma_y, sigma_yaw) for a planar step u = (dx, dy, dyaw)."""
        trans, rot = float(np.hypot(u[0], u[1])), abs(float(u[2]))
        s_t = self.trans_per_m * trans + self.trans_per_rad * rot + self.trans_floor
        s_r = self.rot_per_rad * rot + self.rot_per_m * trans + self.rot_floor
        return np.array([s_t, s_t, s_r])

    def full_sigma(self, T_u: F64) -> F64:
        """Six standard deviations (x, y, z, then a rotation vector in the base frame) for a 6-DOF step T_u."""
        trans = float(np.linalg.norm(T_u[:3, 3]))
        angle = float(np.arccos(np.clip((np.trace(T_u[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))
        s_t = self.trans_per_m * trans + self.trans_per_rad * angle + self.trans_floor
        s_r = self.rot_per_rad * angle + self.rot_per_m * trans + self.rot_floor
        return np.array([s_t, s_t, s_t, s_r, s_r, s_r])


def odometry_increment(T_odom_prev: F64, T_odom_curr: F64) -> F64:
    """u_t = T_prev^-1 T_curr (4, 4): the motion expressed in the previous base frame."""
    return np.asarray(invert(T_odom_prev) @ T_odom_curr)


#: The noise rows motion adaptation widens, in the base frame (REP-103: x forward, y left, yaw about z),
#: planar (x, y, yaw) and 6-DOF (x, y, z, rx, ry, rz): ``travel``, the forward translation and the yaw,
#: where a slipping or skidding wheel errs; ``sideways``, where a push or a bump carries the robot.
WIDENED_ROWS: dict[str, dict[int, tuple[int, ...]]] = {"travel": {3: (0, 2), 6: (0, 5)},
                                                       "sideways": {3: (1,), 6: (1,)}}


def prediction_call(states: F64, T_u: F64, noise: MotionNoise, key: np.uint64, widen: float = 1.0,
                    along: str = "travel") -> KernelCall:
    """The prediction kernel moving ``states`` (3 or 7, N) in place by T_u (4, 4), noise drawn from ``key``;
    ``widen`` multiplies the noise of the rows ``along`` names (WIDENED_ROWS) only: a wide part of motion
    adaptation, which spread evenly over six dimensions would leave too few particles where the slip
    went."""
    if states.shape[0] == _kernels.PLANAR_DIM:
        u = planar_from_matrix(T_u)
        kernel, sigma = _kernels.predict_planar, noise.planar_sigma(u)
    else:
        xyz, q = xyz_quat_from_matrix(T_u)
        u = np.ascontiguousarray(np.concatenate([xyz, q]), dtype=np.float64)
        kernel, sigma = _kernels.predict_full, noise.full_sigma(T_u)
    if widen != 1.0:
        sigma[list(WIDENED_ROWS[along][sigma.size])] *= widen
    return KernelCall(kernel, (states, u, sigma, key), "predict")


def predict(
    states: F64, T_u: F64, noise: MotionNoise, key: np.uint64, start: int = 0, end: int | None = None
) -> None:
    """Move particles [start, end) of ``states`` (D, N) in place, on the calling thread."""
    prediction_call(states, T_u, noise, key)(start, states.shape[1] if end is None else end)
