import numpy as np

from rgbd_mcl.mcl._random import normals, stream_key


def test_draws_are_a_pure_function_of_key_and_counter():
    k = stream_key(7, 3, 1)
    np.testing.assert_array_equal(normals(k, 10, 5), normals(k, 0, 15)[10:])
    assert not np.array_equal(normals(stream_key(7, 3, 2), 0, 5), normals(k, 0, 5))


def test_normals_have_unit_moments():
    x = normals(stream_key(1), 0, 100_000)
    assert abs(x.mean()) < 0.02 and abs(x.std() - 1) < 0.02
    assert abs(np.mean(x**4) - 3) < 0.1
