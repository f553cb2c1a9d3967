import numpy as np
import pytest

from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.pipeline.config import LocalizerConfig
from rgbd_mcl.pipeline.simulated import RunOptions, localize_route
from rgbd_mcl.sim.world import prepare_world


@pytest.fixture(scope="module")
def quick_world(tmp_path_factory):
    return prepare_world(seed=0, quick=True, cache_dir=tmp_path_factory.mktemp("cache"))


def test_tracking_on_the_quick_route_beats_odometry(quick_world):
    _, summary = localize_route(quick_world, RunOptions(LocalizerConfig(FilterConfig(particles=100, points=200))))
    assert summary["iterations"] == len(quick_world.localization)
    assert summary["ate_rmse_m"] < 0.03 and summary["ate_max_m"] < 0.08
    assert summary["yaw_rmse_deg"] < 1.0
    assert summary["ate_rmse_m"] < summary["odometry_ate_rmse_m"] / 3


def test_same_seed_same_trajectory(quick_world):
    options = RunOptions(LocalizerConfig(FilterConfig(particles=50, points=100, seed=5)), iterations=15)
    a, _ = localize_route(quick_world, options)
    b, _ = localize_route(quick_world, options)
    np.testing.assert_array_equal([r.estimate.state for r in a], [r.estimate.state for r in b])
