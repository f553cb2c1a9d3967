import colorsys

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rgbd_mcl.color import color_distance, hsv_from_rgb, mean_hsv, rgb_from_hsv


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*[st.integers(0, 255)] * 3), min_size=1, max_size=20))
def test_hsv_matches_colorsys_and_round_trips(rows):
    rgb = np.array(rows, np.uint8)
    hsv = hsv_from_rgb(rgb)
    for (r, g, b), (h, s, v) in zip(rows, hsv):
        eh, es, ev = colorsys.rgb_to_hsv(r / 255, g / 255, b / 255)
        assert abs(s - es) < 1e-6 and abs(v - ev) < 1e-6
        if es > 0:
            assert min(abs(h - eh), 1 - abs(h - eh)) < 1e-5
    np.testing.assert_allclose(rgb_from_hsv(hsv) * 255, rgb, atol=1e-3)


def test_distance_is_circular_and_saturation_weighted():
    red_lo, red_hi = np.array([0.01, 1.0, 1.0]), np.array([0.99, 1.0, 1.0])
    cyan = np.array([0.51, 1.0, 1.0])
    assert color_distance(red_lo, red_hi) < 0.05
    assert color_distance(red_lo, cyan) > 0.99
    grey_a, grey_b = np.array([0.0, 0.0, 0.5]), np.array([0.5, 0.0, 0.5])
    assert color_distance(grey_a, grey_b) == 0.0


def test_mean_hsv_wraps_hue():
    hsv = np.array([[0.98, 1.0, 1.0], [0.02, 1.0, 1.0], [0.5, 0.0, 0.2]], np.float32)
    out = mean_hsv(hsv, np.array([0, 0, 1]), 2)
    assert min(out[0, 0], 1 - out[0, 0]) < 1e-5
    np.testing.assert_allclose(out[1], [0.0, 0.0, 0.2], atol=1e-6)
