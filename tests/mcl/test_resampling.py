import numpy as np

from rgbd_mcl.mcl._random import stream_key
from rgbd_mcl.mcl.resampling import order_by_weight, paper_parents, regenerate, systematic_parents


def test_paper_scheme_keeps_best_half_and_copies_best_quarter():
    logw = np.log(np.array([0.1, 0.5, 0.05, 0.3, 0.02, 0.01, 0.015, 0.005]))
    parents, first_new = paper_parents(logw)
    order = order_by_weight(logw)
    assert first_new == 4
    np.testing.assert_array_equal(parents[:4], order[:4])
    np.testing.assert_array_equal(parents[4:], [order[0], order[1], order[0], order[1]])


def test_weights_stay_with_their_particles_through_sorting():
    rng = np.random.default_rng(1)
    states = rng.normal(size=(3, 40))
    states[0] = np.arange(40)  # x names the particle
    logw = rng.normal(size=40)
    parents, first_new = paper_parents(logw)
    new = regenerate(states, parents, first_new, np.zeros(3), stream_key(0))
    # The kept half is the best half, each state with the weight it had before the sort.
    kept = new[0, :first_new].astype(int)
    assert set(kept) == set(np.argsort(-logw)[:first_new])
    np.testing.assert_array_equal(logw[kept], np.sort(logw)[::-1][:first_new])
    np.testing.assert_array_equal(new[1:, :first_new], states[1:, kept])


def test_regeneration_noise_only_on_new_particles():
    states = np.zeros((3, 8))
    parents, first_new = paper_parents(np.arange(8.0))
    new = regenerate(states, parents, first_new, np.array([0.1, 0.1, 0.1]), stream_key(2))
    assert (new[:, :first_new] == 0).all() and (new[:, first_new:] != 0).all()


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
