import numpy as np
import pytest

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import camera_mount, matrix_from_planar
from rgbd_mcl.map import build_index
from rgbd_mcl.mcl._random import normals, stream_key
from rgbd_mcl.mcl.filter import _PREDICT, FilterConfig, MonteCarloLocalizer
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.parallel import STRATEGY_NAMES, make_executor
from rgbd_mcl.pipeline.run import run
from tests.builders import steps_towards_wall, wall_map


@pytest.fixture(scope="module")
def world():
    m = wall_map()
    return m, build_index("grid", m, 0.08), camera_mount(0.8, 15.0)


def odometry_x_error(steps):
    """Dead reckoning's error along x (odometry and map share the start pose here)."""
    return np.array([abs(s.T_odom_base[0, 3] - s.T_map_base_true[0, 3]) for s in steps])


def test_tracking_corrects_odometry_drift(world):
    m, index, T_bc = world
    mcl = Localizer(index.point_map, None, T_bc, FilterConfig(particles=200, seed=1), index=index)
    steps = steps_towards_wall(m, T_bc)
    mcl.initialize(steps[0].T_map_base_true)
    records = run(mcl, steps)
    # x is observable from the wall (odometry alone ends 4 cm off); y is not, so it is left out.
    x_err = [abs(r.T_map_base[0, 3] - s.T_map_base_true[0, 3]) for r, s in zip(records, steps)]
    assert max(x_err[5:]) < 0.02
    assert np.mean(x_err[-5:]) < odometry_x_error(steps)[-5:].mean() / 3
    assert all(r.yaw_error_deg < 2.0 for r in records[5:])


def test_predict_only_when_no_observation(world):
    _, index, T_bc = world
    mcl = MonteCarloLocalizer(index, T_bc, FilterConfig(particles=16))
    mcl.init_tracking(np.eye(4))
    before = mcl.states.copy()
    mcl.step(matrix_from_planar(0.1, 0.0, 0.0), None)
    assert np.allclose(mcl.states[0] - before[0], 0.1 * np.cos(before[2]), atol=0.02)
    assert np.allclose(mcl.log_weights, -np.log(16))


def test_same_seed_same_trajectory_and_another_seed_differs(world):
    m, index, T_bc = world
    steps = steps_towards_wall(m, T_bc, n=6)

    def trajectory(seed):
        mcl = Localizer(index.point_map, None, T_bc, FilterConfig(particles=64, seed=seed), index=index)
        mcl.initialize(steps[0].T_map_base_true)
        return np.array([r.estimate.state for r in run(mcl, steps)])

    np.testing.assert_array_equal(trajectory(3), trajectory(3))
    assert not np.array_equal(trajectory(3), trajectory(4))


@pytest.mark.parametrize("resampling", ["paper", "systematic"])
def test_trajectory_is_bit_identical_for_every_strategy_and_thread_count(world, resampling):
    m, index, T_bc = world
    steps = steps_towards_wall(m, T_bc, n=5)
    results = {}
    for strategy in STRATEGY_NAMES:
        for threads in [1] if strategy == "serial" else [1, 2, 3, 4]:
            with make_executor(strategy, threads) as ex:
                mcl = Localizer(index.point_map, None, T_bc, FilterConfig(particles=50, resampling=resampling), index=index, executor=ex)
                mcl.initialize(steps[0].T_map_base_true)
                run(mcl, steps)
                results[strategy, threads] = (mcl.filter.states.copy(), mcl.filter.log_weights.copy())
    reference = results["serial", 1]
    for key, (states, logw) in results.items():
        np.testing.assert_array_equal(states, reference[0], err_msg=str(key))
        np.testing.assert_array_equal(logw, reference[1], err_msg=str(key))


def test_6dof_state_tracks_too(world):
    m, index, T_bc = world
    mcl = Localizer(index.point_map, None, T_bc, FilterConfig(particles=200, state="6dof", seed=2), index=index)
    steps = steps_towards_wall(m, T_bc)
    mcl.initialize(steps[0].T_map_base_true)
    records = run(mcl, steps)
    x_err = [abs(r.T_map_base[0, 3] - s.T_map_base_true[0, 3]) for r, s in zip(records, steps)]
    assert max(x_err[5:]) < 0.03
    assert np.mean(x_err[-5:]) < odometry_x_error(steps)[-5:].mean() / 3


def test_bad_configuration_is_refused():
    with pytest.raises(ConfigError, match="particles"):
        FilterConfig(particles=1)
    with pytest.raises(ConfigError, match="resampling"):
        FilterConfig(resampling="magic")  # type: ignore[arg-type]


def test_prediction_noise_is_keyed_by_seed_and_iteration_with_the_motion_model_spread(world):
    """From particles at the origin a 10 cm step spreads x and y by 0.05 * 0.1 + 0.003 = 8 mm and yaw by
    0.02 * 0.1 + 0.002 = 4 mrad (the default MotionNoise); each iteration draws fresh noise."""
    _, index, T_bc = world
    n = 4000
    mcl = MonteCarloLocalizer(index, T_bc, FilterConfig(particles=n, seed=9))
    T_u = matrix_from_planar(0.1, 0.0, 0.0)
    moved = []
    for iteration in (5, 6):
        mcl.set_particles(np.zeros((3, n)))
        mcl.iteration = iteration
        mcl.predict(T_u)
        moved.append(mcl.states.copy())
    a, b = moved
    np.testing.assert_allclose(a.std(axis=1), [0.008, 0.008, 0.004], rtol=0.05)
    np.testing.assert_allclose(a.mean(axis=1), [0.1, 0.0, 0.0], atol=5e-4)
    assert np.corrcoef(a[0], b[0])[0, 1] < 0.1  # not the same draws again
    # particle i's noise comes from counters 4 i, 4 i + 1, 4 i + 2 of the key (seed, iteration, predict)
    key = stream_key(9, 5, _PREDICT)
    expected = np.array([normals(key, 4 * i, 3) for i in range(n)]).T * np.array([[0.008], [0.008], [0.004]])
    expected[0] += 0.1
    np.testing.assert_allclose(a, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("state", ["planar", "6dof"])
def test_tracking_start_has_the_default_spread_and_wrapped_angles(world, state):
    """Default start spread: 5 cm in x and y, 3 deg of yaw (planar); 5, 5, 2 cm and 2 deg about each axis
    of the base (6-DOF, a rotation vector in the base frame), drawn around the pose; a start heading near
    +pi wraps into [-pi, pi) (planar), unit quaternions (6-DOF)."""
    from scipy.spatial.transform import Rotation

    from rgbd_mcl.mcl.state import matrices_from_states

    _, index, T_bc = world
    n = 20000
    mcl = MonteCarloLocalizer(index, T_bc, FilterConfig(particles=n, state=state, seed=5))
    yaw = np.pi - 0.01
    T = matrix_from_planar(4.0, -3.5, yaw)  # beyond +-pi: positions must not be wrapped
    mcl.init_tracking(T)
    if state == "planar":
        sigma = [0.05, 0.05, np.deg2rad(3)]
        offset = mcl.states - np.array([4.0, -3.5, yaw])[:, None]
        offset[-1] = (offset[-1] + np.pi) % (2 * np.pi) - np.pi  # yaw about +-pi
        assert (np.abs(mcl.states[-1]) <= np.pi).all() and (mcl.states[-1] < 0).any()  # wrapped, not > pi
    else:
        sigma = [0.05, 0.05, 0.02] + [np.deg2rad(2)] * 3
        poses = matrices_from_states(mcl.states)
        rotvec = Rotation.from_matrix(np.swapaxes(poses[:, :3, :3], 1, 2) @ T[:3, :3]).inv().as_rotvec()
        offset = np.vstack([(poses[:, :3, 3] - T[:3, 3]).T, rotvec.T])
        np.testing.assert_allclose(np.linalg.norm(mcl.states[3:], axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(offset.std(axis=1), sigma, rtol=0.03)
    np.testing.assert_allclose(offset.mean(axis=1), 0.0, atol=0.002)
    again = MonteCarloLocalizer(index, T_bc, FilterConfig(particles=n, state=state, seed=6))
    again.init_tracking(T)
    assert not np.array_equal(again.states, mcl.states)  # another seed, another draw


