"""The deadline controller: points per frame for a target rate."""

import pytest

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.mcl.deadline import DeadlineController

PARTICLES = 200


def test_first_iteration_starts_low_then_the_budget_is_spent():
    c = DeadlineController(30.0, min_points=50, max_points=500)
    assert c.next_points(PARTICLES) == 50
    # 50 x 200 pairs in 1 ms: 100 ns per pair; 80 % of 33.3 ms affords 1333 points, clamped to 500
    assert not c.update(1.0, 50, PARTICLES)
    assert c.ns_per_pair == pytest.approx(100.0)
    assert c.next_points(PARTICLES) == 500


def test_slow_iterations_lower_the_points_and_count_misses():
    c = DeadlineController(100.0, min_points=50, max_points=500, initial_points=400)
    assert c.next_points(PARTICLES) == 400
    assert c.update(25.0, 400, PARTICLES)  # 25 ms > the 10 ms deadline
    lowered = c.next_points(PARTICLES)
    assert 50 <= lowered < 400
    assert c.misses == 1 and c.iterations == 1 and c.miss_rate == 1.0
    for _ in range(5):
        c.update(1000.0, lowered, PARTICLES)  # far too slow: the floor holds
    assert c.next_points(PARTICLES) == 50
    assert c.misses == 6


def test_fast_iterations_raise_the_points_up_to_the_ceiling():
    c = DeadlineController(30.0, min_points=10, max_points=300, initial_points=20)
    previous = c.next_points(PARTICLES)
    c.update(30.0, previous, PARTICLES)  # slow at first: the estimate is high
    low = c.next_points(PARTICLES)
    for _ in range(40):
        c.update(0.5, c.next_points(PARTICLES), PARTICLES)
    assert c.next_points(PARTICLES) > low
    assert c.next_points(PARTICLES) == 300
    assert c.misses == 0


def test_settles_where_a_fixed_plus_per_pair_cost_meets_the_target():
    fixed_ms, ns = 4.0, 150.0
    c = DeadlineController(50.0, min_points=1, max_points=10_000)
    for _ in range(60):
        n = c.next_points(PARTICLES)
        c.update(fixed_ms + ns * n * PARTICLES * 1e-6, n, PARTICLES)
    n = c.next_points(PARTICLES)
    target = c.headroom * c.deadline_ms
    assert fixed_ms + ns * n * PARTICLES * 1e-6 == pytest.approx(target, rel=0.02)
    assert c.misses == 0


@pytest.mark.parametrize("kwargs", [{"rate_hz": 0.0}, {"rate_hz": 30.0, "min_points": 0},
                                    {"rate_hz": 30.0, "min_points": 100, "max_points": 50},
                                    {"rate_hz": 30.0, "headroom": 1.5}, {"rate_hz": 30.0, "rise": 0.0}])
def test_bad_settings_are_config_errors(kwargs):
    with pytest.raises(ConfigError):
        DeadlineController(**kwargs)


def test_after_settling_a_slow_iteration_counts_more_than_a_fast_one():
    c = DeadlineController(30.0, settle=0)
    c.update(1.0, 50, PARTICLES)  # 100 ns per pair
    c.update(2.0, 50, PARTICLES)  # 200: weight rise = 0.5
    assert c.ns_per_pair == pytest.approx(150.0)
    c.update(0.5, 50, PARTICLES)  # 50: weight fall = 0.15
    assert c.ns_per_pair == pytest.approx(150.0 - 0.15 * 100.0)
