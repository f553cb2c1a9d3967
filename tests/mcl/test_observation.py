"""Observation.subset: numpy's draw without replacement, in the frame's order."""

from __future__ import annotations

import numpy as np
import pytest

from rgbd_mcl.mcl._random import generator
from rgbd_mcl.mcl.observation import Observation


@pytest.mark.parametrize("size, n", [(734, 500), (501, 500), (20_000, 500), (50_000, 300)])
def test_a_subset_is_numpys_choice_without_replacement_sorted(size, n):
    rng = np.random.default_rng(size)
    obs = Observation(rng.random((size, 3)), rng.random((size, 3)))
    pick = np.sort(generator(3, size).choice(size, size=n, replace=False))  # numpy's default draw
    got = obs.subset(n, generator(3, size))
    np.testing.assert_array_equal(got.points, obs.points[pick])
    np.testing.assert_array_equal(got.hsv, obs.hsv[pick])
    assert obs.subset(size, generator(3, size)) is obs
