import numpy as np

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
