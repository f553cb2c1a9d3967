import numpy as np
import pytest

from rgbd_mcl.datasets.odometry import (
    DEFAULT_WHEEL_NOISE,
    OdometryNoise,
    WheelSlip,
    relative_motion,
    simulate_wheel_odometry,
    slip_bursts,
)
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import matrix_from_planar, wrap_angle
from rgbd_mcl.sim import localization_route


@pytest.fixture(scope="module")
def route(apartment):
    return localization_route(apartment)


def position_error(odom, truth):
    return np.hypot(*(odom[:, :2] - truth[:, :2]).T)


def test_without_noise_odometry_is_the_ground_truth(route):
    np.testing.assert_allclose(simulate_wheel_odometry(route.poses, 0.0), route.poses, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_default_odometry_drifts_beyond_30_cm_ate_over_the_route(route, seed):
    odom = simulate_wheel_odometry(route.poses, seed=seed)
    np.testing.assert_array_equal(odom[0], route.poses[0])  # starts at the true start pose
    err = position_error(odom, route.poses)
    assert np.sqrt(np.mean(err**2)) >= 0.3
    quarter = len(err) // 4
    assert err[-1] > 2 * err[quarter]  # drift accumulates
    assert err[-1] < 3.0  # but it is still odometry, not noise


def test_same_seed_same_odometry(route):
    a, b = simulate_wheel_odometry(route.poses, seed=4), simulate_wheel_odometry(route.poses, seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, simulate_wheel_odometry(route.poses, seed=5))


def test_less_noise_less_drift(route):
    ate = lambda k: np.sqrt(
        np.mean(position_error(simulate_wheel_odometry(route.poses, k, seed=0), route.poses) ** 2)
    )
    assert ate(0.25) < ate(1.0)


def test_per_step_motion_stays_close_to_the_truth(route):
    odom = simulate_wheel_odometry(route.poses, seed=0)
    true_m, odom_m = relative_motion(route.poses), relative_motion(odom)
    # per step: at most a few percent of the motion plus the per-metre yaw drift
    assert np.abs(odom_m[:, 1] - true_m[:, 1]).max() < 0.15 * np.abs(true_m[:, 1]).max()
    dyaw = wrap_angle(odom_m[:, 0] + odom_m[:, 2] - true_m[:, 0] - true_m[:, 2])
    assert np.abs(dyaw).max() < 0.01
    zero = {k: 0.0 for k in OdometryNoise._fields if k != "drift_axis"}
    assert DEFAULT_WHEEL_NOISE.scaled(0.0) == OdometryNoise(**zero, drift_axis=DEFAULT_WHEEL_NOISE.drift_axis)


def test_rejects_bad_poses():
    with pytest.raises(ConfigError):
        simulate_wheel_odometry(np.zeros((5, 2)))


def test_fractions_and_deviations_out_of_range_are_refused(tmp_path, capsys) -> None:
    from rgbd_mcl.cli import main
    from rgbd_mcl.trajectory import Trajectory, write_tum

    gt = tmp_path / "gt.txt"
    write_tum(gt, Trajectory(np.arange(5.0), matrix_from_planar(np.linspace(0, 1, 5), 0.0, 0.0)))
    # refused by the option's type before the run, naming the option
    for flag, value in (("--scale-translation", "12"), ("--trans-m-per-m", "-0.1")):
        assert main(["odometry", "simulate", str(gt), "-o", str(tmp_path / "o.txt"), flag, value]) == 2
        assert f"argument {flag}: expected a finite number" in capsys.readouterr().err
    # and by the library for a caller that builds the noise itself
    from rgbd_mcl.datasets.odometry import simulate_odometry

    with pytest.raises(ConfigError, match="scale_translation: expected a fraction"):
        simulate_odometry(Trajectory(np.arange(5.0), matrix_from_planar(np.linspace(0, 1, 5), 0.0, 0.0)),
                          OdometryNoise(scale_translation=12))
    assert not (tmp_path / "o.txt").exists()


def test_wheel_slip_over_reads_at_thresholds_and_on_fast_turns_only(route):
    from rgbd_mcl.sim.apartment import door_thresholds

    slip, doors = WheelSlip(), door_thresholds()
    trans, yaw, kick = slip_bursts(route.poses, slip, doors, np.random.default_rng(0))
    near = (np.linalg.norm(route.poses[1:, None, :2] - doors[None], axis=2) < slip.threshold_radius).any(axis=1)
    assert near.any() and (trans[near] == slip.threshold_scale).all() and (trans[~near] == 0).all()
    assert np.count_nonzero(kick) == np.count_nonzero(np.diff(np.r_[0, near.astype(int)]) == 1)  # one per crossing
    fast = np.abs(wrap_angle(np.diff(route.poses[:, 2]))) > slip.turn_rate
    starts = np.flatnonzero(np.diff(np.r_[0, (yaw > 0).astype(int)]) == 1)
    assert starts.size >= 3 and fast[starts].all()  # every skid begins on a fast turn
    # slipping wheels: the same noise draws, the odometry ends further off than without the bursts
    clean = simulate_wheel_odometry(route.poses, seed=0)
    slipped = simulate_wheel_odometry(route.poses, seed=0, slip=slip, thresholds=doors)
    assert position_error(slipped, route.poses)[-1] > 1.5 * position_error(clean, route.poses)[-1]
    np.testing.assert_array_equal(simulate_wheel_odometry(route.poses, seed=0, slip=None, thresholds=doors), clean)
