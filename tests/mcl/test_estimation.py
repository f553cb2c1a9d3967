import numpy as np
import pytest

from rgbd_mcl.mcl.estimation import estimate


def test_estimate_ignores_a_distant_minor_mode_and_wraps_yaw():
    rng = np.random.default_rng(0)
    main = np.vstack([rng.normal(1.0, 0.02, 300), rng.normal(2.0, 0.02, 300), rng.normal(np.pi, 0.05, 300)])
    minor = np.vstack([rng.normal(5.0, 0.02, 100), rng.normal(5.0, 0.02, 100), rng.normal(0.0, 0.05, 100)])
    states = np.hstack([main, minor])
    states[2] = (states[2] + np.pi) % (2 * np.pi) - np.pi
    result = estimate(states, np.zeros(400))
    assert abs(result.state[0] - 1.0) < 0.01 and abs(result.state[1] - 2.0) < 0.01
    assert abs(abs(result.state[2]) - np.pi) < 0.02
    assert abs(result.cluster_weight - 0.75) < 1e-9
    assert 0.01 < np.sqrt(result.covariance[2, 2]) < 0.1


def test_6dof_mean_and_covariance_on_the_rotation_manifold():
    from scipy.spatial.transform import Rotation

    from rgbd_mcl.mcl.state import perturbed_states

    rng = np.random.default_rng(1)
    # a camera looking straight down (pitch 90 deg: roll/pitch/yaw's singular pose)
    truth = np.concatenate([[1.0, 2.0, 0.5], Rotation.from_euler("ZYX", [0.7, np.pi / 2, 0.0]).as_quat()])
    sigma = np.array([0.02, 0.03, 0.01, 0.02, 0.04, 0.01])
    states = perturbed_states(truth, rng.normal(size=(6, 4000)) * sigma[:, None])
    states[3:, ::2] *= -1.0  # q and -q are one rotation
    result = estimate(states, np.zeros(4000))
    error = Rotation.from_quat(result.state[3:]).inv() * Rotation.from_quat(truth[3:])
    assert np.rad2deg(error.magnitude()) < 0.2
    np.testing.assert_allclose(result.state[:3], truth[:3], atol=2e-3)
    np.testing.assert_allclose(np.sqrt(np.diag(result.covariance)), sigma, rtol=0.05)
    assert result.cluster_weight == pytest.approx(1.0)


def _sets(rows: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A tracking-like set around (1, 2, yaw near pi: wrapping) plus a far minor mode, with peaked weights."""
    from rgbd_mcl.mcl.state import perturbed_states

    rng = np.random.default_rng(seed)
    if rows == 3:
        centre = np.array([1.0, 2.0, 3.1])
        sigma = np.array([0.05, 0.05, 0.1])
    else:
        centre = np.array([1.0, 2.0, 0.3, 0.1, -0.2, 0.95, 0.2])
        centre[3:] /= np.linalg.norm(centre[3:])
        sigma = np.array([0.05, 0.05, 0.02, 0.05, 0.05, 0.1])
    states = perturbed_states(centre, rng.normal(size=(sigma.size, n)) * sigma[:, None])
    states[:2, n - n // 5:] += 3.0  # a minor mode out of the cluster's radius
    if rows == 7:
        states[3:, ::3] *= -1.0  # q and -q are one rotation
    return states, rng.normal(0.0, 20.0, n)


@pytest.mark.parametrize("rows", [3, 7])
@pytest.mark.parametrize("n", [7, 200, 5000])
def test_compiled_estimate_equals_the_numpy_reference(rows, n):
    from tests.mcl.reference_estimate import estimate as reference

    for seed in range(3):
        states, log_weights = _sets(rows, n, seed)
        got, want = estimate(states, log_weights), reference(states, log_weights)
        np.testing.assert_allclose(got.state, want.state, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got.covariance, want.covariance, rtol=1e-9, atol=1e-15)
        assert got.cluster_weight == pytest.approx(want.cluster_weight, rel=1e-12)


def test_estimate_covariance_is_of_the_cluster_only_and_symmetric():
    states, log_weights = _sets(3, 400, 4)
    log_weights[:] = 0.0
    result = estimate(states, log_weights)
    assert result.cluster_weight == pytest.approx(0.8)  # the minor fifth is out of the cluster
    np.testing.assert_array_equal(result.covariance, result.covariance.T)
    assert np.sqrt(result.covariance[0, 0]) < 0.07  # the 3 m mode would make it ~1.2 m
