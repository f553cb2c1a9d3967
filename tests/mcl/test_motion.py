import numpy as np

from rgbd_mcl.geometry import matrix_from_planar, matrix_from_xyz_rpy, planar_from_matrix
from rgbd_mcl.mcl._random import stream_key
from rgbd_mcl.mcl.motion import MotionNoise, odometry_increment, predict
from rgbd_mcl.mcl.state import matrices_from_states, state_from_matrix
from tests.mcl.reference_estimate import rotation_offsets

NO_NOISE = MotionNoise(0, 0, 0, 0, 0, 0)


def test_planar_prediction_composes_in_the_particle_frame():
    states = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, np.pi / 2]])
    T_u = matrix_from_planar(1.0, 0.0, 0.1)
    predict(states, T_u, NO_NOISE, stream_key(0))
    np.testing.assert_allclose(states.T, [[1.0, 0.0, 0.1], [1.0, 2.0, np.pi / 2 + 0.1]], atol=1e-12)


def test_full_prediction_matches_matrix_product():
    rng = np.random.default_rng(3)
    # pitches of +-90 deg included: the quaternion state has no singular orientation
    rpy = np.vstack([rng.uniform(-0.5, 0.5, (4, 3)), [[0.3, np.pi / 2, -0.7], [1.0, -np.pi / 2, 2.0]]])
    T = matrix_from_xyz_rpy(rng.normal(size=(6, 3)), rpy)
    states = np.stack([state_from_matrix(t, 6) for t in T], axis=1)
    T_u = matrix_from_xyz_rpy(np.array([0.2, 0.05, 0.01]), np.array([0.01, -0.02, 0.1]))
    predict(states, T_u, NO_NOISE, stream_key(0))
    np.testing.assert_allclose(matrices_from_states(states), T @ T_u, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(states[3:], axis=0), 1.0, atol=1e-12)


def test_full_prediction_noise_is_a_rotation_in_the_base_frame():
    n = 20000
    noise = MotionNoise(trans_per_m=0.0, trans_per_rad=0.0, rot_per_rad=0.0, rot_per_m=0.0, trans_floor=0.0,
                        rot_floor=0.05)
    # a camera looking straight down, where roll and yaw are one axis for Euler angles
    T0 = matrix_from_xyz_rpy(np.zeros(3), np.array([0.4, np.pi / 2, 0.0]))
    states = np.repeat(state_from_matrix(T0, 6)[:, None], n, axis=1)
    predict(states, np.eye(4), noise, stream_key(2))
    offsets = rotation_offsets(states, state_from_matrix(T0, 6))
    np.testing.assert_allclose(offsets.std(axis=1), 0.05, rtol=0.03)
    assert np.abs(offsets.mean(axis=1)).max() < 2e-3


def test_noise_spread_follows_the_motion_and_is_reproducible():
    n = 20000
    noise = MotionNoise(trans_per_m=0.1, trans_per_rad=0.0, rot_per_rad=0.0, rot_per_m=0.05, trans_floor=0.0,
                        rot_floor=0.0)
    a = np.zeros((3, n))
    predict(a, matrix_from_planar(2.0, 0.0, 0.0), noise, stream_key(5))
    assert abs(a[0].mean() - 2.0) < 0.01
    assert abs(a[1].std() - 0.2) < 0.01 and abs(a[2].std() - 0.1) < 0.005
    b = np.zeros((3, n))
    predict(b, matrix_from_planar(2.0, 0.0, 0.0), noise, stream_key(5), 0, n // 3)
    predict(b, matrix_from_planar(2.0, 0.0, 0.0), noise, stream_key(5), n // 3, n)
    np.testing.assert_array_equal(a, b)


def test_odometry_increment_recovers_relative_motion():
    T0, T1 = matrix_from_planar(1.0, 1.0, 0.5), matrix_from_planar(1.5, 1.2, 0.7)
    u = odometry_increment(T0, T1)
    np.testing.assert_allclose(T0 @ u, T1, atol=1e-12)
    assert planar_from_matrix(u)[2] == np.float64(0.7 - 0.5) or abs(planar_from_matrix(u)[2] - 0.2) < 1e-12


def test_noise_sigmas_have_the_hand_computed_values():
    noise = MotionNoise()  # 0.05 m/m, 0.01 m/rad, 0.05 rad/rad, 0.02 rad/m; floors 3 mm, 2 mrad
    # planar step of 0.5 m (0.3, 0.4) turning -0.2 rad: 0.025 + 0.002 + 0.003 and 0.01 + 0.01 + 0.002
    np.testing.assert_allclose(noise.planar_sigma(np.array([0.3, 0.4, -0.2])), [0.030, 0.030, 0.022], rtol=1e-12)
    # 6-DOF step of 0.4 m turning 0.3 rad about z: 0.02 + 0.003 + 0.003 and 0.015 + 0.008 + 0.002
    T_u = matrix_from_xyz_rpy(np.array([0.24, 0.32, 0.0]), np.array([0.0, 0.0, 0.3]))
    np.testing.assert_allclose(noise.full_sigma(T_u), [0.026] * 3 + [0.025] * 3, rtol=1e-12)
    # half a turn about x: the angle is pi (trace -1), also when rounding pushes the trace past -1 ...
    for eps in (0.0, 1e-12):
        half_turn = np.diag([1.0 + eps, -1.0 - eps, -1.0 - eps, 1.0])
        expected = [0.01 * np.pi + 0.003] * 3 + [0.05 * np.pi + 0.002] * 3
        np.testing.assert_allclose(noise.full_sigma(half_turn), expected, rtol=1e-9)
    # ... and none (trace 3) when it pushes the trace past 3: the floors, not NaN
    np.testing.assert_allclose(noise.full_sigma(np.diag([1 + 1e-12] * 3 + [1.0])), [0.003] * 3 + [0.002] * 3,
                               rtol=1e-6)
