"""The 6-DOF state (position + unit quaternion): no heading is special, even where Euler angles lock."""

import numpy as np
import pytest

from rgbd_mcl.geometry import camera_mount, matrix_from_planar
from rgbd_mcl.map import build_index
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.pipeline.run import run
from tests.builders import Step, observe

#: A z-up world turned y-up (REP-103's z becomes +y): what SUN3D and many SLAM exports use.
W_YUP_ZUP = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])
T_BC = camera_mount(0.8, 15.0)


@pytest.fixture(scope="module")
def yup_index(room_map: ColorPointMap):
    xyz = room_map.xyz.astype(np.float64) @ W_YUP_ZUP[:3, :3].T
    return build_index("grid", ColorPointMap(xyz, room_map.hsv), 0.08)


def steps_heading(point_map: ColorPointMap, heading: float, n: int = 16) -> list[Step]:
    """A ground robot in the y-up room driving 30 cm along ``heading`` (about the world's up axis, +y),
    weaving a little; odometry over-reads distance by 10 % and turns 0.3 deg per step too much."""
    out = []
    for i in range(n):
        s = 0.02 * i
        yaw = heading + 0.05 * np.sin(i / 3)
        T_true = W_YUP_ZUP @ matrix_from_planar(2.0 + s * np.cos(heading), 1.5 + s * np.sin(heading), yaw)
        T_odom = W_YUP_ZUP @ matrix_from_planar(
            2.0 + 1.1 * s * np.cos(heading), 1.5 + 1.1 * s * np.sin(heading), yaw + np.deg2rad(0.3) * i)
        out.append(Step(float(i), T_odom, observe(point_map, T_true, T_BC, seed=i), T_true))
    return out


def tracking_errors(index, heading: float) -> tuple[float, float, float, float]:
    """Over the second half of the drive: the worst position (m) and rotation (deg) error, the largest
    rotation spread the estimate reports (deg, the root of its covariance's rotation trace) and the
    smallest share of the weight in its cluster."""
    steps = steps_heading(index.point_map, heading)
    mcl = Localizer(index.point_map, None, T_BC, FilterConfig(particles=150, state="6dof", seed=1), index=index)
    mcl.initialize(steps[0].T_map_base_true)
    records = run(mcl, steps)
    pos, rot, spread, share = [], [], [], []
    for r, s in list(zip(records, steps))[len(steps) // 2 :]:
        pos.append(np.linalg.norm(r.T_map_base[:3, 3] - s.T_map_base_true[:3, 3]))
        R = r.T_map_base[:3, :3].T @ s.T_map_base_true[:3, :3]
        rot.append(np.rad2deg(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
        spread.append(np.rad2deg(np.sqrt(np.trace(r.estimate.covariance[3:, 3:]))))
        share.append(r.estimate.cluster_weight)
    return max(pos), max(rot), max(spread), min(share)


def test_y_up_heading_of_90_degrees_tracks_as_well_as_any_other(yup_index):
    # In the y-up world R = Ry(heading) Rx(-90 deg): roll/pitch/yaw's pitch is the heading, so +-90 deg
    # is their gimbal lock; a quaternion state must not care.
    errors = {h: tracking_errors(yup_index, np.deg2rad(h)) for h in (0.0, 90.0, -90.0, 89.5)}
    print({h: np.round(e, 3) for h, e in errors.items()})
    ref_pos, ref_rot, ref_spread, ref_share = errors[0.0]
    assert ref_pos < 0.03 and ref_rot < 1.5
    for heading, (pos, rot, spread, share) in errors.items():
        assert pos < max(1.5 * ref_pos, 0.02), (heading, errors)
        assert rot < max(1.5 * ref_rot, 1.0), (heading, errors)
        # the uncertainty it reports, and the particles it trusts, do not depend on the heading either
        assert spread < 2.0 * ref_spread, (heading, errors)
        assert share > 0.8 * ref_share, (heading, errors)
