"""Resampling: the parents each scheme picks, and what ``ParticleFilter.resample`` makes of them
(the filter's own code path: the kept particles bit-identical to their parents, noise on the rest only)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rgbd_mcl.map import ColorPointMap, build_index
from rgbd_mcl.mcl._random import normals, stream_key
from rgbd_mcl.mcl.filter import _RESAMPLE, FilterConfig, ParticleFilter, kernel_bandwidth
from rgbd_mcl.mcl.resampling import (
    order_by_weight,
    paper_parents,
    paper_resampled,
    systematic_parents,
    systematic_resampled,
)
from rgbd_mcl.parallel import make_executor

SIGMA = (0.01, 0.02, 0.005)


def test_paper_scheme_keeps_best_half_and_copies_best_quarter():
    logw = np.log(np.array([0.1, 0.5, 0.05, 0.3, 0.02, 0.01, 0.015, 0.005]))
    parents, first_new = paper_parents(logw)
    assert first_new == 4
    np.testing.assert_array_equal(order_by_weight(logw), [1, 3, 0, 2, 4, 6, 5, 7])
    np.testing.assert_array_equal(parents, [1, 3, 0, 2, 1, 3, 1, 3])


def test_paper_scheme_on_odd_and_tiny_sets():
    # N = 7: the best 4 kept (N - N // 2), 3 copies of the best N // 4 = 1; ties keep index order
    parents, first_new = paper_parents(np.array([0.0, 3.0, 1.0, 3.0, 2.0, -1.0, 0.5]))
    assert first_new == 4
    np.testing.assert_array_equal(parents, [1, 3, 4, 2, 1, 1, 1])
    parents, first_new = paper_parents(np.array([1.0, 2.0, 0.0, 3.0]))
    assert first_new == 2
    np.testing.assert_array_equal(parents, [3, 1, 3, 3])


def localizer(n: int, resampling: str = "paper", seed: int = 4, executor=None) -> ParticleFilter:
    """A filter over a one-point map (resampling never looks at the map), states with x naming the
    particle, and random weights."""
    one = ColorPointMap(np.zeros((1, 3), np.float32), np.zeros((1, 3), np.float32))
    cfg = FilterConfig(particles=n, resampling=resampling, regeneration_sigma=SIGMA, seed=seed)  # type: ignore[arg-type]
    mcl = ParticleFilter(build_index("grid", one, 0.1), np.eye(4), cfg, executor)
    rng = np.random.default_rng(seed)
    states = np.vstack([np.arange(n), rng.normal(size=n), rng.uniform(-3.0, 3.0, n)])  # yaw needs no wrap
    mcl.set_particles(states)
    mcl.log_weights = rng.normal(size=n)
    mcl.iteration = 7
    return mcl


@pytest.mark.parametrize("resampling", ["paper", "systematic"])
def test_resample_keeps_parents_bit_identical_and_jitters_only_the_copies(resampling):
    mcl = localizer(40, resampling)
    before, logw = mcl.states.copy(), mcl.log_weights.copy()
    if resampling == "paper":
        parents, first_new = paper_parents(logw)
        assert first_new == 20
    else:
        parents, first_new = systematic_parents(logw, mcl.config.seed, mcl.iteration)
        assert 0 < first_new < 40  # random weights: some particles are copied more than once
    sigma = np.array(SIGMA)
    if resampling == "systematic":  # the regularising kernel: h times the weighted spread, never below SIGMA
        spread = np.sqrt(np.diag(mcl.estimate().covariance))
        sigma = np.maximum(sigma, kernel_bandwidth(40, 3) * spread)
    mcl.resample()
    after = mcl.states
    np.testing.assert_array_equal(after[:, :first_new], before[:, parents[:first_new]])
    # the regenerated particles moved by the noise of their own counters (8 i + row), keyed by
    # (seed, iteration, resample phase); nothing else moved
    key = stream_key(mcl.config.seed, 7, _RESAMPLE)
    noise = np.array([normals(key, 8 * i, 3) for i in range(first_new, 40)]).T * sigma[:, None]
    np.testing.assert_allclose(after[:, first_new:], before[:, parents[first_new:]] + noise, rtol=0, atol=1e-12)
    assert (np.abs(after[:, first_new:] - before[:, parents[first_new:]]) > 0).all()
    np.testing.assert_array_equal(mcl.log_weights, np.full(40, -np.log(40)))


def test_resample_keeps_the_best_half_with_their_weights_through_the_sort():
    mcl = localizer(40)
    logw = mcl.log_weights.copy()
    mcl.resample()
    kept = mcl.states[0, :20].astype(int)  # x names the particle
    np.testing.assert_array_equal(logw[kept], np.sort(logw)[::-1][:20])
    np.testing.assert_array_equal(np.round(mcl.states[0, 20:]).astype(int) % 40, np.tile(kept[:10], 2))


def test_regeneration_noise_has_the_configured_spread():
    mcl = localizer(8000)
    before = mcl.states.copy()
    parents, first_new = paper_parents(mcl.log_weights)
    mcl.resample()
    moved = mcl.states[:, first_new:] - before[:, parents[first_new:]]
    np.testing.assert_allclose(moved.std(axis=1), SIGMA, rtol=0.05)
    np.testing.assert_allclose(moved.mean(axis=1), 0.0, atol=0.002)


def test_resample_is_the_same_on_every_thread_count():
    reference = localizer(50)
    reference.resample()
    with make_executor("pool", 3) as ex:
        threaded = localizer(50, executor=ex)
        threaded.resample()
    np.testing.assert_array_equal(threaded.states, reference.states)


def test_systematic_follows_weights_and_is_reproducible():
    w = np.random.default_rng(4).random(500) ** 4
    w /= w.sum()
    parents, first_repeat = systematic_parents(np.log(w), 0, 0)
    counts = np.bincount(parents, minlength=500)
    assert len(set(parents[:first_repeat])) == first_repeat  # first copies, then the repeats
    assert set(parents[first_repeat:]) <= set(parents[:first_repeat])
    # Low variance: every particle is copied floor(N w) or ceil(N w) times.
    assert (counts >= np.floor(500 * w) - 1e-9).all() and (counts <= np.ceil(500 * w) + 1e-9).all()
    logw = np.log(np.array([0.7, 0.2, 0.1, 1e-9]))
    np.testing.assert_array_equal(systematic_parents(logw, 3, 9)[0], systematic_parents(logw, 3, 9)[0])


def test_systematic_known_answer():
    # weights 0.5, 0.25, 0.25, 0: pointers (u + j) / 4 for j < 4 land twice on 0, once on 1 and 2
    parents, first_repeat = systematic_parents(np.log(np.array([0.5, 0.25, 0.25, 1e-300])), 0, 0)
    assert first_repeat == 3
    np.testing.assert_array_equal(parents, [0, 1, 2, 0])


def test_ties_keep_index_order_in_a_large_set():
    logw = (np.arange(64) * 7 % 4).astype(float)  # four values, 16 particles each
    expected = np.concatenate([np.flatnonzero(logw == v) for v in (3, 2, 1, 0)])
    np.testing.assert_array_equal(order_by_weight(logw), expected)


def test_systematic_keeps_pointer_order_and_survives_extreme_log_weights():
    w = np.random.default_rng(4).random(500) ** 4
    parents, first_repeat = systematic_parents(np.log(w / w.sum()), 0, 0)
    assert (np.diff(parents[:first_repeat]) > 0).all() and (np.diff(parents[first_repeat:]) >= 0).all()
    # log-likelihood products lie far below 0: the weights are taken relative to the best
    logw = np.array([-1000.0, -1000.7, -1001.2, -1000.1])
    np.testing.assert_array_equal(systematic_parents(logw, 2, 5)[0], systematic_parents(logw + 1000.0, 2, 5)[0])


def test_systematic_offset_is_drawn_per_seed_and_iteration():
    logw = np.log(np.array([0.45, 0.35, 0.2]))  # 3 pointers: which particle gets two depends on the offset
    by_iteration = {tuple(systematic_parents(logw, 0, it)[0]) for it in range(20)}
    by_seed = {tuple(systematic_parents(logw, seed, 0)[0]) for seed in range(20)}
    assert len(by_iteration) > 1 and len(by_seed) > 1


@pytest.mark.parametrize("rows", [3, 7])
@pytest.mark.parametrize(("n", "size"), [(40, None), (7, None), (40, 13), (10, 50), (4, 4)])
def test_compiled_resampling_is_the_numpy_statement(rows, n, size):
    rng = np.random.default_rng(n)
    states = rng.normal(size=(rows, n))
    log_weights = np.round(rng.normal(size=n), 1)  # rounded: ties, which the stable rank order breaks by index
    new, first_new = paper_resampled(states, log_weights, size)
    parents, keep = paper_parents(log_weights, size)
    assert first_new == keep
    np.testing.assert_array_equal(new, states[:, parents])


def test_kernel_bandwidth_is_silvermans_rule() -> None:
    assert kernel_bandwidth(400, 6) == pytest.approx((4 / (400 * 8)) ** 0.1)
    assert kernel_bandwidth(200, 3) == pytest.approx((4 / (200 * 5)) ** (1 / 7))
    assert kernel_bandwidth(10_000, 3) < kernel_bandwidth(100, 3) < 1.0  # more particles, a finer kernel


def test_systematic_copies_get_a_kernel_of_the_posterior_spread_above_the_floor() -> None:
    """A compact set (10 cm of spread): the repeated copies' jitter is h times the weighted spread, wider
    than the 1 cm floor; the paper's regenerated half gets the floor alone."""
    n = 200
    rng = np.random.default_rng(5)
    for resampling, expected_scale in (("systematic", True), ("paper", False)):
        mcl = localizer(n, resampling)
        mcl.set_particles(np.vstack([rng.normal(0, 0.1, n), rng.normal(0, 0.1, n), rng.normal(0, 0.05, n)]))
        mcl.log_weights = 0.1 * rng.normal(size=n)
        before = mcl.states.copy()
        if resampling == "systematic":
            parents = systematic_parents(mcl.log_weights, mcl.config.seed, mcl.iteration)
        else:
            parents = paper_parents(mcl.log_weights)
        spread = np.sqrt(np.diag(mcl.estimate().covariance))
        mcl.resample()
        moved = mcl.states[:, parents[1]:] - before[:, parents[0][parents[1]:]]
        ratio = moved.std(axis=1) / np.array(SIGMA)
        if expected_scale:
            np.testing.assert_allclose(moved.std(axis=1), kernel_bandwidth(n, 3) * spread, rtol=0.3)
            assert (ratio > 1.5).all()
        else:
            np.testing.assert_allclose(ratio, 1.0, rtol=0.3)


@settings(max_examples=200, deadline=None)
@given(n=st.integers(4, 400), size=st.integers(4, 600), spread=st.sampled_from([0.0, 0.1, 3.0, 300.0]),
       seed=st.integers(0, 1000), iteration=st.integers(0, 10**6))
def test_compiled_systematic_resampling_is_the_numpy_statement_exactly(n, size, spread, seed, iteration):
    rng = np.random.default_rng([n, size, seed])
    logw = rng.normal(0.0, spread, n) if spread else np.zeros(n)
    states = rng.normal(size=(7, n))
    parents, first_repeat = systematic_parents(logw, seed, iteration, size)
    new, first = systematic_resampled(states, logw, seed, iteration, size)
    assert first == first_repeat
    np.testing.assert_array_equal(new, states[:, parents])
