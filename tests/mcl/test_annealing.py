import dataclasses

import numpy as np
import pytest

from rgbd_mcl.cli import build_parser
from rgbd_mcl.cli.demo import filter_config
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import camera_mount, matrix_from_planar
from rgbd_mcl.map import build_index
from rgbd_mcl.map.free_space import FreeSpace
from rgbd_mcl.mcl.annealing import Annealing
from rgbd_mcl.mcl.filter import FilterConfig, ParticleFilter, filter_config_from_dict
from rgbd_mcl.mcl.recovery import recovered_after
from rgbd_mcl.pipeline.config import LocalizerConfig
from rgbd_mcl.pipeline.simulated import RunOptions, localize_route
from rgbd_mcl.sim.world import prepare_world
from tests.builders import observe, wall_map


def test_the_schedule_grows_by_its_factor_until_the_tracking_likelihood():
    a = Annealing(start=1.0, growth=1.3)
    factors = [a.factor(k, 17.0) for k in range(13)]
    np.testing.assert_allclose(factors[:11], 1.3 ** np.arange(11) / 17.0)
    assert factors[11] == factors[12] == 1.0  # 1.3^11 = 17.9: the tracking likelihood from the 12th on


@pytest.mark.parametrize(("fields", "named"), [({"start": 0.001}, "annealing.start"),
                                               ({"growth": 1.0}, "annealing.growth"),
                                               ({"growth": "fast"}, "annealing.growth")])
def test_a_schedule_that_never_sharpens_is_refused(fields, named):
    with pytest.raises(ConfigError, match=named):
        Annealing(**fields)


def test_a_config_document_carries_the_schedule_or_none():
    assert filter_config_from_dict({"annealing": {"start": 2.0}}).annealing == Annealing(start=2.0)
    assert filter_config_from_dict({"annealing": None}).annealing is None
    with pytest.raises(ConfigError, match="annealing: unknown field"):
        filter_config_from_dict({"annealing": {"begin": 2.0}})
    with pytest.raises(ConfigError, match="^annealing: expected an Annealing or None, got int$"):
        filter_config_from_dict({"annealing": 3})


def wall_filter(annealing: Annealing | None) -> tuple[ParticleFilter, FreeSpace]:
    m = wall_map()
    config = FilterConfig(particles=50, seed=4, annealing=annealing)
    free = FreeSpace(np.ones((30, 40), bool), np.array([0.0, -2.0]), 0.1, 0.0)
    return ParticleFilter(build_index("grid", m, 0.08), camera_mount(0.8, 15.0), config), free


def test_a_global_start_weighs_its_corrections_by_the_schedule_then_tracks():
    m, T_bc = wall_map(), camera_mount(0.8, 15.0)
    annealed, free = wall_filter(Annealing(start=1.0, growth=1.3))
    sharp, _ = wall_filter(None)
    for mcl in (annealed, sharp):
        mcl.init_global(free)
    obs = observe(m, matrix_from_planar(1.0, 0.0, 0.0), T_bc, seed=1)
    relative = []
    for _ in range(2):  # no resampling: the weights carry over, and the two sets stay equal
        for mcl in (annealed, sharp):
            mcl.step(np.eye(4), obs, resample=False)
        np.testing.assert_array_equal(annealed.states, sharp.states)
        relative.append([mcl.log_weights - mcl.log_weights[0] for mcl in (annealed, sharp)])
    (a1, s1), (a2, s2) = relative
    np.testing.assert_allclose(a1, s1 / 17.0, rtol=1e-9, atol=1e-12)  # the first correction: 1 point of 17
    np.testing.assert_allclose(a2 - a1, (s2 - s1) * 1.3 / 17.0, rtol=1e-9, atol=1e-12)  # the second: 1.3
    assert annealed.annealed == 2
    for _ in range(9):
        annealed.step(np.eye(4), obs)
    assert annealed.annealed is None and annealed.annealing_factor() == 1.0  # the 12th correction tracks
    annealed.init_global(free)
    assert annealed.annealed == 0
    annealed.init_tracking(np.eye(4))
    assert annealed.annealed is None and annealed.annealing_factor() == 1.0


def test_a_lookalike_place_hit_closer_at_the_start_does_not_take_the_set():
    """Seed 9 of the simulated apartment: the first draws fall closer to a place 63 cm to the side than to
    the truth, which fits every frame better (0.3 nats per point); with the tracking likelihood from the
    first correction the set settled there and stayed 49 cm off for the whole run."""
    demo = build_parser().parse_args(["demo", "--global", "--seed", "9", "--particles", "200"])
    config = dataclasses.replace(filter_config(demo), seed=9)
    world = prepare_world(seed=0)  # the default cache, as the demo's
    records, _ = localize_route(world, RunOptions(LocalizerConfig(config), global_start=True, iterations=60))
    errors = [r.position_error_m for r in records]
    after = recovered_after(errors, 0, 0.2, 10)
    assert errors[0] > 0.3 and after is not None and after <= 20, errors
    assert max(errors[-10:]) < 0.03


def test_a_recoverys_reinitialisation_is_annealed_like_a_global_start():
    from rgbd_mcl.mcl.recovery import AugmentedRecovery

    mcl, free = wall_filter(Annealing())
    mcl.init_tracking(matrix_from_planar(1.0, 0.0, 0.0))
    AugmentedRecovery(free)._reinit(mcl, mcl.estimate(), 0.1)
    assert mcl.annealed == 0 and mcl.annealing_factor() == 1.0 / 17.0
