import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rgbd_mcl import geometry as g


def test_planar_round_trip_and_composition():
    T = g.matrix_from_planar([1.0, -2.0], [0.5, 3.0], [0.3, -3.0])
    np.testing.assert_allclose(g.planar_from_matrix(T), [[1.0, 0.5, 0.3], [-2.0, 3.0, -3.0]])
    a, b = g.matrix_from_planar(1.0, 0.0, np.pi / 2), g.matrix_from_planar(1.0, 0.0, 0.0)
    np.testing.assert_allclose(g.planar_from_matrix(a @ b), [1.0, 1.0, np.pi / 2], atol=1e-12)


def test_rpy_and_quaternion_round_trips():
    rng = np.random.default_rng(0)
    xyz, rpy = rng.normal(size=(5, 3)), rng.uniform(-1.2, 1.2, (5, 3))
    T = g.matrix_from_xyz_rpy(xyz, rpy)
    xyz2, rpy2 = g.xyz_rpy_from_matrix(T)
    np.testing.assert_allclose(xyz2, xyz)
    np.testing.assert_allclose(rpy2, rpy, atol=1e-12)
    # R = Rz(yaw) Ry(pitch) Rx(roll)
    r, p, y = rpy[0]
    Rz, Ry, Rx = (Rotation.from_euler(a, v).as_matrix() for a, v in (("z", y), ("y", p), ("x", r)))
    np.testing.assert_allclose(T[0, :3, :3], Rz @ Ry @ Rx, atol=1e-12)
    t, q = g.xyz_quat_from_matrix(T)
    assert (q[:, 3] >= 0).all()
    np.testing.assert_allclose(g.matrix_from_xyz_quat(t, q), T, atol=1e-12)


def test_invert_and_transform_points():
    T = g.matrix_from_xyz_rpy(np.array([1.0, 2.0, 3.0]), np.array([0.1, -0.4, 2.0]))
    np.testing.assert_allclose(g.invert(T) @ T, np.eye(4), atol=1e-12)
    p = np.array([[0.5, -1.0, 2.0]])
    np.testing.assert_allclose(g.transform_points(g.invert(T), g.transform_points(T, p)), p, atol=1e-12)


def test_camera_mount_looks_forward_and_down():
    T = g.camera_mount(height=0.8, tilt_deg=15.0)
    optical_axis = T[:3, :3] @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(optical_axis, [np.cos(np.deg2rad(15)), 0.0, -np.sin(np.deg2rad(15))], atol=1e-12)
    right = T[:3, :3] @ np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(right, [0.0, -1.0, 0.0], atol=1e-12)
    assert T[2, 3] == pytest.approx(0.8)


def test_wrap_angle():
    np.testing.assert_allclose(g.wrap_angle(np.array([np.pi + 0.1, -np.pi - 0.1, 0.2])), [-np.pi + 0.1, np.pi - 0.1, 0.2])


@pytest.mark.filterwarnings("error")  # 1e300 entries must not overflow into a warning
def test_is_rigid_takes_rotations_and_nothing_else():
    T = g.matrix_from_xyz_rpy(np.array([1e6, -2.0, 0.5]), np.array([0.1, -0.2, 3.0]))
    assert g.is_rigid(T) and g.is_rigid(np.eye(4))
    reflected, scaled, huge, last_row = T.copy(), T.copy(), T.copy(), T.copy()
    reflected[:3, 0] *= -1.0
    scaled[:3, :3] *= 1.01
    huge[0, 0] = 1e300
    last_row[3, 0] = 0.5
    for bad in (reflected, scaled, huge, last_row, np.full((4, 4), np.nan), np.eye(3)):
        assert not g.is_rigid(bad)
