import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from rgbd_mcl.mcl._random import drawn, generator, normals, stream_key


def test_draws_are_a_pure_function_of_key_and_counter():
    k = stream_key(7, 3, 1)
    np.testing.assert_array_equal(normals(k, 10, 5), normals(k, 0, 15)[10:])
    assert not np.array_equal(normals(stream_key(7, 3, 2), 0, 5), normals(k, 0, 5))


def test_normals_have_unit_moments():
    x = normals(stream_key(1), 0, 100_000)
    assert abs(x.mean()) < 0.02 and abs(x.std() - 1) < 0.02
    assert abs(np.mean(x**4) - 3) < 0.1


def _draws(rng: np.random.Generator) -> tuple:
    return rng.random(), rng.choice(734, size=500, replace=False), rng.normal(size=7), rng.integers(0, 2**40, 3)


@pytest.mark.parametrize("seed, words", [(0, (5, 0x5A)), (2**31 - 1, (10**6, 3)), (7, ())])
def test_a_reused_generator_draws_what_a_fresh_one_does(seed, words):
    drawn(_draws, 99, 1)  # leaves the thread's generator mid-stream
    want, got = _draws(generator(seed, *words)), drawn(_draws, seed, *words)
    for a, b in zip(want, got, strict=True):
        np.testing.assert_array_equal(a, b)


def test_each_thread_draws_from_its_own_generator():
    barrier = threading.Barrier(2)

    def both_at_once(rng: np.random.Generator) -> float:
        barrier.wait(timeout=10)  # the other thread re-keys its generator meanwhile
        return float(rng.random())

    with ThreadPoolExecutor(2) as pool:
        got = list(pool.map(lambda s: drawn(both_at_once, s, 1), [3, 4]))
    assert got == [generator(3, 1).random(), generator(4, 1).random()]
