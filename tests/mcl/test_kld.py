"""Adaptive particle counts (KLD sampling): the bound, the count, and a global search that shrinks."""

import itertools

import numpy as np
import pytest
from scipy.stats import chi2

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.kld import KLDConfig, kld_bound, kld_particle_count
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.parallel import make_executor
from rgbd_mcl.pipeline.run import run
from tests.builders import T_BC, Step, observe, route


def test_bound_is_the_chi_square_quantile_over_twice_epsilon():
    # Fox 2003: n = chi2_{k-1, 1-delta} / (2 epsilon); Wilson-Hilferty's form is within a percent
    for k in (5, 30, 300):
        exact = chi2.ppf(0.99, k - 1) / (2 * 0.05)
        assert kld_bound(k, 0.05, 2.326) == pytest.approx(exact, rel=0.01)
    assert kld_bound(1, 0.05, 2.326) == 0.0


def test_count_follows_the_spread_of_the_weights():
    cfg = KLDConfig(min_particles=50, max_particles=3000, keep_share=0.0)
    rng = np.random.default_rng(0)
    n = 3000
    spread = np.vstack([rng.uniform(0, 10, n), rng.uniform(0, 8, n), rng.uniform(-np.pi, np.pi, n)])
    flat = np.zeros(n)
    assert kld_particle_count(spread, flat, cfg, 0, 0) == 3000  # thousands of bins: the maximum
    peaked = flat.copy()
    peaked[:20] = 50.0  # all the weight on 20 particles: at most 20 bins
    assert kld_particle_count(spread, peaked, cfg, 0, 0) < 1000
    tight = np.vstack([rng.normal(5.2, 0.02, n), rng.normal(4.2, 0.02, n), rng.normal(0.1, 0.01, n)])
    assert kld_particle_count(tight, flat, cfg, 0, 0) == 50  # one bin: the minimum
    assert kld_particle_count(spread, peaked, cfg, 0, 0) == kld_particle_count(spread, peaked, cfg, 0, 0)


def test_bad_bounds_are_refused():
    with pytest.raises(ConfigError, match="min_particles"):
        KLDConfig(min_particles=500, max_particles=100)


def drive(point_map: ColorPointMap, n: int) -> list[Step]:
    poses = route(n)
    return [Step(0.1 * i, T, observe(point_map, T, T_BC, seed=i), T) for i, T in enumerate(poses)]


@pytest.mark.parametrize("state", ["planar", "6dof"])
def test_global_search_starts_wide_and_shrinks_to_the_tracking_count_once_found(room_map, state):
    config = FilterConfig(particles=100, state=state, seed=3, adaptive=KLDConfig(100, 3000))
    loc = Localizer(room_map, None, T_BC, config)
    loc.initialize_global()
    start = loc.filter.states.copy()
    assert start.shape[1] == 3000
    if state == "6dof":  # a ground robot: base level on the floor, only the yaw is unknown
        np.testing.assert_allclose(start[3:5], 0.0, atol=1e-12)
        assert np.ptp(start[2]) == 0.0 and abs(start[2, 0]) < 0.05
    records = run(loc, drive(room_map, 20))
    counts = [r.estimate.particles for r in records]
    errors = [r.position_error_m for r in records]
    assert counts[0] == 3000  # the best half of a uniform set is spread all over the room ...
    assert all(b >= a // 2 for a, b in itertools.pairwise(counts))  # ... it shrinks at most by half ...
    assert max(counts[-5:]) < 450  # ... down to a few bins' worth (the tracking count is the floor)
    assert max(errors[-4:]) < 0.05


def test_adaptive_run_is_identical_for_every_thread_count(room_map):
    steps = drive(room_map, 5)
    results = []
    for strategy, threads in (("serial", 1), ("pool", 3), ("prange", 2)):
        with make_executor(strategy, threads) as ex:
            cfg = FilterConfig(particles=60, state="6dof", seed=5, adaptive=KLDConfig(60, 1500))
            loc = Localizer(room_map, None, T_BC, cfg, executor=ex)
            loc.initialize_global()
            counts = [r.estimate.particles for r in run(loc, steps)]
            results.append((counts, loc.filter.states.copy()))
    for counts, states in results[1:]:
        assert counts == results[0][0]
        np.testing.assert_array_equal(states, results[0][1])


def test_a_set_shrinks_by_at_most_half_per_iteration():
    cfg = KLDConfig(min_particles=50, max_particles=3000)
    tight = np.vstack([np.full(2000, 5.2), np.full(2000, 4.2), np.full(2000, 0.1)])
    assert kld_particle_count(tight, np.zeros(2000), cfg, 0, 0) == 1000
    assert kld_particle_count(tight[:, :60], np.zeros(60), cfg, 0, 0) == 50
