"""Augmented MCL (rgbd_mcl.mcl.recovery): the statistic, the decisions, determinism, and the kidnapped robot
of the simulated apartment."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from rgbd_mcl.cli import main
from rgbd_mcl.datasets.odometry import OdometryNoise
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import camera_mount, matrix_from_planar
from rgbd_mcl.map import build_index
from rgbd_mcl.map.free_space import FreeSpace
from rgbd_mcl.mcl.estimation import point_likelihood
from rgbd_mcl.mcl.filter import FilterConfig, ParticleFilter
from rgbd_mcl.mcl.likelihood import SensorModel
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.mcl.motion import odometry_increment
from rgbd_mcl.mcl.recovery import AugmentedRecovery, RecoveryConfig, recovered_after
from rgbd_mcl.parallel import STRATEGY_NAMES, make_executor
from rgbd_mcl.pipeline.config import LocalizerConfig
from rgbd_mcl.pipeline.run import Step, run
from rgbd_mcl.pipeline.simulated import RunOptions, localize_route
from rgbd_mcl.sim.kidnap import kidnapped_world, target_route
from rgbd_mcl.sim.world import prepare_world
from tests.builders import observe, wall_map

#: The floor in front of test_sensor_model's wall (x = 3): x in [0, 3], y in [-2, 2].
FLOOR = FreeSpace(np.ones((40, 30), bool), np.array([0.0, -2.0]), 0.1)
#: The scripted tests set the per-point likelihood themselves: a floor of ~0 keeps the statistic equal to
#: the likelihood they script, so their hand-computed averages hold.
SCRIPTED = SensorModel(outlier=1e-15)


@pytest.fixture(scope="module")
def wall():
    m = wall_map()
    return m, build_index("grid", m, 0.08), camera_mount(0.8, 15.0)


def kidnap_steps(m, T_bc, n=40, at=15):
    """Standing still facing the wall at x = 0.5; from ``at`` on the camera sees it from (2.0, -1.0)."""
    here, there = matrix_from_planar(0.5, 0.4, 0.0), matrix_from_planar(2.0, -1.0, 0.6)
    return [
        Step(
            float(i),
            here,
            observe(m, here if i < at else there, T_bc, n=150, seed=i),
            here if i < at else there,
        )
        for i in range(n)
    ]


def test_point_likelihood_is_per_point_and_uses_the_best_particles():
    per_point = np.log(np.array([0.9, 0.8, 0.1, 0.1]))
    assert point_likelihood(per_point, 2) == pytest.approx(0.85)
    # above a floor of 0.1: 0.9 -> 8/9 and 0.8 -> 7/9; points at the floor count as nothing explained
    assert point_likelihood(per_point, 2, outlier=0.1) == pytest.approx(0.5 * (8 / 9 + 7 / 9))
    assert point_likelihood(np.log(np.full(4, 0.1)), 2, outlier=0.1) == pytest.approx(0.0, abs=1e-9)
    assert point_likelihood(per_point, 10) == pytest.approx(0.475)


def test_filter_exposes_the_untempered_per_point_likelihood(wall):
    m, index, T_bc = wall
    T = matrix_from_planar(0.5, 0.4, 0.0)
    values = {}
    for points in (40, 300):
        mcl = ParticleFilter(index, T_bc, FilterConfig(particles=32, points=points))
        mcl.init_tracking(T, np.array([0.005, 0.005, 0.002]))
        mcl.step(np.eye(4), observe(m, T, T_bc, n=points, seed=1))
        values[points] = point_likelihood(mcl.point_log_likelihood, 8)
        mcl.step(np.eye(4), None)
        assert mcl.point_log_likelihood is None  # predict only: nothing to judge the fit by
    # the same fit whatever |Z'| is, unlike the product over the points
    assert values[40] == pytest.approx(values[300], rel=0.1)
    assert values[300] > 0.5


def test_no_alarm_while_tracking_and_a_reinit_after_a_kidnapping(wall):
    m, index, T_bc = wall
    steps = kidnap_steps(m, T_bc, n=55)  # the re-initialised set anneals for 11 corrections, then confirms
    mcl = Localizer(index.point_map, None, T_bc, FilterConfig(particles=100, points=150, seed=3), index=index)
    mcl.initialize(steps[0].T_map_base_true)
    hook = mcl.filter.after_step = AugmentedRecovery(FLOOR, RecoveryConfig(global_particles=2000))
    records = run(mcl, steps)
    assert hook.summary(before=15)["false_alarms"] == 0
    reinits = [e for e in hook.events if e.kind == "reinit"]
    assert reinits and 15 <= reinits[0].iteration <= 20
    assert max(e.particles for e in reinits) == 2000
    assert mcl.filter.states.shape[1] == 100  # shrunk back to the tracking count once found
    assert records[-1].position_error_m < 0.05
    assert mcl.config.regeneration_sigma == FilterConfig().regeneration_sigma  # tracking noise restored


def test_recovery_is_the_same_for_every_strategy(wall):
    m, index, T_bc = wall
    steps = kidnap_steps(m, T_bc, n=25, at=12)
    results = {}
    for strategy in STRATEGY_NAMES:
        with make_executor(strategy, 1 if strategy == "serial" else 3) as ex:
            mcl = Localizer(index.point_map, None, T_bc, FilterConfig(particles=60, points=150, seed=7), index=index, executor=ex)
            mcl.initialize(steps[0].T_map_base_true)
            hook = mcl.filter.after_step = AugmentedRecovery(FLOOR, RecoveryConfig(global_particles=500))
            run(mcl, steps)
            results[strategy] = (mcl.filter.states.copy(), hook.events)
    reference = results["serial"]
    assert any(e.kind == "reinit" for e in reference[1])
    for strategy, (states, events) in results.items():
        np.testing.assert_array_equal(states, reference[0], err_msg=strategy)
        assert events == reference[1], strategy


def test_decisions_on_a_scripted_likelihood(wall):
    """The hook's decisions from the statistic alone: steady, a partial drop (injections, then a
    re-initialisation when they do not help), a collapse (re-initialisation, cooldown, exploration)."""
    _, index, T_bc = wall
    cfg = RecoveryConfig(global_particles=400, cooldown=4, patience=3, confirm=3, warmup=5)
    mcl = ParticleFilter(index, T_bc, FilterConfig(particles=100, sensor=SCRIPTED))
    mcl.init_tracking(matrix_from_planar(1.0, 0.0, 0.0))
    hook = AugmentedRecovery(FLOOR, cfg)
    est = mcl.estimate()._replace(cluster_weight=1.0)

    def feed(p: float, times: int) -> None:
        for _ in range(times):
            mcl.point_log_likelihood = np.full(mcl.states.shape[1], math.log(p))
            hook(mcl, est)
            mcl.iteration += 1

    feed(0.8, 30)
    assert hook.events == [] and hook.ratio == pytest.approx(1.0)
    feed(0.4, 4)  # w_fast falls to ratios 0.75, 0.63, 0.56, 0.53: below threshold, above severe
    assert [e.kind for e in hook.events] == ["inject", "inject"]
    assert 0 < hook.events[0].particles <= cfg.max_fraction * 100
    feed(0.4, 2)  # more than `patience` injections in a row did not mend it
    assert [e.kind for e in hook.events][-2:] == ["inject", "reinit"] and mcl.states.shape[1] == 400
    n_events = len(hook.events)
    feed(0.1, 3)  # cooldown: no new decision, only exploration draws
    assert len(hook.events) == n_events and hook.explored_particles == 3 * 40
    feed(0.1, 2)
    assert hook.events[-1].kind == "reinit"
    feed(0.85, 12)  # found: confirmed after 3 good corrections, then halved back to 100 particles
    assert [e.particles for e in hook.events if e.kind == "shrink"] == [200, 100]
    assert not hook.recovering and mcl.states.shape[1] == 100


def scripted(cfg: RecoveryConfig, wall) -> tuple[ParticleFilter, AugmentedRecovery]:
    _, index, T_bc = wall
    # the paper's scheme: its regenerated copies are where injections land (the hand-computed test)
    mcl = ParticleFilter(index, T_bc, FilterConfig(particles=100, resampling="paper", sensor=SCRIPTED))
    mcl.init_tracking(matrix_from_planar(1.0, 0.0, 0.0))
    return mcl, AugmentedRecovery(FLOOR, cfg)


def feed(mcl: ParticleFilter, hook: AugmentedRecovery, ps: list[float]) -> list[tuple[float, float]]:
    """Hand the hook corrections whose every particle scored ``p`` per point; (w_slow, w_fast) after each."""
    est = mcl.estimate()._replace(cluster_weight=1.0)
    out = []
    for p in ps:
        mcl.point_log_likelihood = np.full(mcl.states.shape[1], math.log(p))
        hook(mcl, est)
        mcl.iteration += 1
        out.append((hook.w_slow, hook.w_fast))
    return out


def test_averages_start_as_running_means(wall):
    # k = 1 sets both; then the step is max(alpha, 1 / k): slow 1/2, 1/3 (the running mean 0.6),
    # fast 0.6 both times: 0.9 + 0.6 (0.6 - 0.9) = 0.72, 0.72 + 0.6 (0.3 - 0.72) = 0.468
    mcl, hook = scripted(RecoveryConfig(alpha_slow=0.2, alpha_fast=0.6), wall)
    got = feed(mcl, hook, [0.9, 0.6, 0.3])
    np.testing.assert_allclose(got, [(0.9, 0.9), (0.75, 0.72), (0.6, 0.468)], rtol=1e-12)
    assert hook.corrections == 3 and hook.events == []  # still warming up


def test_averages_and_injection_sizes_follow_hand_computed_values(wall):
    """alpha_slow 0.2 (0.02 while the ratio is below threshold), alpha_fast 0.6, after 60 steady
    corrections at 0.8 (so 1 / k < 0.02 no longer matters):

    p    w_slow                             w_fast                           ratio  action
    0.4  0.8 + 0.2 (0.4 - 0.8) = 0.72       0.8 - 0.6 * 0.4 = 0.56           0.778  none
    0.4  0.72 - 0.2 * 0.32 = 0.656          0.56 - 0.6 * 0.16 = 0.464        0.707  none
    0.2  0.656 - 0.2 * 0.456 = 0.5648       0.464 - 0.6 * 0.264 = 0.3056     0.541  inject round(0.459 * 25) = 11
    0.2  0.5648 - 0.02 * 0.3648 = 0.557504  0.3056 - 0.6 * 0.1056 = 0.24224  0.435  inject round(0.565 * 25) = 14
    0.1  0.557504 - 0.02 * 0.457504         0.24224 - 0.6 * 0.14224          0.286  re-initialise (< severe)
         = 0.54835392                       = 0.156896
    """
    cfg = RecoveryConfig(alpha_slow=0.2, alpha_fast=0.6, warmup=4, regeneration_sigma=None)
    mcl, hook = scripted(cfg, wall)
    assert feed(mcl, hook, [0.8] * 60)[-1] == pytest.approx((0.8, 0.8), rel=1e-12)
    got = feed(mcl, hook, [0.4, 0.4, 0.2])
    np.testing.assert_allclose(got, [(0.72, 0.56), (0.656, 0.464), (0.5648, 0.3056)], rtol=1e-9)
    assert [(e.iteration, e.kind, e.particles) for e in hook.events] == [(62, "inject", 11)]
    assert hook.events[0].ratio == pytest.approx(0.3056 / 0.5648, rel=1e-9)
    before = mcl.states.copy()
    got = feed(mcl, hook, [0.2])
    np.testing.assert_allclose(got, [(0.557504, 0.24224)], rtol=1e-9)
    assert [(e.kind, e.particles) for e in hook.events] == [("inject", 11), ("inject", 14)]
    # the paper's scheme: the last 14 (the regenerated copies) are drawn over the floor, the rest kept
    np.testing.assert_array_equal(mcl.states[:, :86], before[:, :86])
    assert (mcl.states[:, 86:] != before[:, 86:]).all()
    assert FLOOR.contains(mcl.states[:2, 86:].T).all()
    got = feed(mcl, hook, [0.1])
    np.testing.assert_allclose(got, [(0.54835392, 0.156896)], rtol=1e-9)
    assert hook.events[-1].kind == "reinit" and hook.events[-1].particles == 100
    assert hook.events[-1].ratio == pytest.approx(0.156896 / 0.54835392, rel=1e-9)
    assert hook.recovering and hook.low_streak == 0
    assert hook.summary(before=63) == {
        "reinitialisations": 1, "injections": 2, "injected_particles": 25, "explored_particles": 0,
        "likelihood_ratio_final": pytest.approx(0.156896 / 0.54835392, rel=1e-9), "false_alarms": 1}


@pytest.mark.parametrize("resampling", ["paper", "systematic"])
def test_shrinking_keeps_the_best_half_or_an_even_subsample(wall, resampling):
    _, index, T_bc = wall
    mcl = ParticleFilter(index, T_bc, FilterConfig(particles=100, resampling=resampling, sensor=SCRIPTED))
    states = np.vstack([np.arange(400.0), np.zeros(400), np.zeros(400)])  # x names the particle
    mcl.set_particles(states)
    mcl.iteration = 17
    hook = AugmentedRecovery(FLOOR)
    hook._shrink(mcl, 100, 0.9)
    # the paper's scheme ranks its set (best first); a systematic set has no order, so every 4th is kept
    kept = np.arange(100.0) if resampling == "paper" else np.round(np.arange(100) * 399 / 99)
    np.testing.assert_array_equal(mcl.states[0], kept)
    assert hook.events == [(17, "shrink", 0.9, 100)]


def test_systematic_set_injects_k_distinct_particles_anywhere(wall):
    cfg = RecoveryConfig(alpha_slow=0.2, alpha_fast=0.6, warmup=4, regeneration_sigma=None)
    _, index, T_bc = wall
    mcl = ParticleFilter(index, T_bc, FilterConfig(particles=100, resampling="systematic", sensor=SCRIPTED))
    mcl.init_tracking(matrix_from_planar(1.0, 0.0, 0.0))
    hook = AugmentedRecovery(FLOOR, cfg)
    feed(mcl, hook, [0.8] * 60 + [0.4, 0.4])
    before = mcl.states.copy()
    feed(mcl, hook, [0.2])  # the same sequence as above: 11 injected, here at random places
    changed = np.flatnonzero((mcl.states != before).any(axis=0))
    assert len(changed) == 11 and FLOOR.contains(mcl.states[:2, changed].T).all()
    assert not np.array_equal(changed, np.arange(89, 100))  # not the paper scheme's regenerated tail


def test_global_draws_of_a_6dof_set_keep_height_roll_and_pitch(wall):
    """A 6-DOF set's global draws keep the estimate's height and tilt (a carried wheeled robot's camera
    keeps both): each drawn rotation is the estimate's turned about the map's z by a uniform angle."""
    from rgbd_mcl.geometry import matrix_from_xyz_rpy
    from rgbd_mcl.mcl.state import matrices_from_states, state_from_matrix

    _, index, T_bc = wall
    mcl = ParticleFilter(index, T_bc, FilterConfig(particles=100, state="6dof", sensor=SCRIPTED))
    mcl.init_tracking(matrix_from_planar(1.0, 0.0, 0.0))
    T_est = np.asarray(matrix_from_xyz_rpy(np.array([1.0, 0.0, 0.3]), np.array([0.05, -0.04, 0.2])))
    est = mcl.estimate()._replace(state=state_from_matrix(T_est, 6))
    out = AugmentedRecovery(FLOOR)._global_states(mcl, est, 500, np.random.default_rng(0))
    assert out.shape == (7, 500)
    T = matrices_from_states(out)
    np.testing.assert_allclose(T[:, 2, 3], 0.3)
    np.testing.assert_allclose(T[:, 2, :3], np.repeat(T_est[None, 2, :3], 500, axis=0), atol=1e-12)  # same tilt
    assert FLOOR.contains(out[:2].T).all() and out[0].std() > 0.5 and out[1].std() > 0.5
    heading = np.arctan2(T[:, 1, 0], T[:, 0, 0])
    assert heading.std() > 1.5  # yaw uniform over the circle


def test_recovery_config_is_checked():
    with pytest.raises(ConfigError, match="alpha_slow < alpha_fast"):
        RecoveryConfig(alpha_slow=0.5, alpha_fast=0.1)
    with pytest.raises(ConfigError, match="severe <= threshold"):
        RecoveryConfig(severe=0.7, threshold=0.6)
    with pytest.raises(ConfigError, match="global_particles"):
        RecoveryConfig(global_particles=2)


def test_recovered_after_needs_the_error_to_stay_low():
    errors = [0.0] * 5 + [2.0] * 5 + [0.1, 0.3] + [0.1] * 10 + [np.nan]
    assert recovered_after(errors, 5, hold=10) == 7
    assert recovered_after(errors, 5, hold=11) is None
    assert recovered_after(errors[:15], 5) is None
    # the defaults: below 20 cm (not at it) for 10 iterations; errors read back from JSON may be null
    assert recovered_after([1.0, None, 0.19] + [0.1] * 9, 0) == 2
    assert recovered_after([1.0] * 3 + [0.1] * 9, 0) is None
    assert recovered_after([0.2] * 12, 0) is None


# ------------------------------------------------------------------------------------ the apartment


@pytest.fixture(scope="module")
def quick_world(tmp_path_factory):
    return prepare_world(seed=0, quick=True, cache_dir=tmp_path_factory.mktemp("cache"))


def test_kidnapped_odometry_has_the_new_motion_without_the_jump(quick_world):
    world = replace(
        quick_world,
        odometry=quick_world.localization.poses.copy(),
        odometry_noise=OdometryNoise().scaled(0.0),
    )
    at = 40
    k = kidnapped_world(world, at, "bedroom")
    target = target_route("bedroom")
    assert len(k.localization) == at + len(target)
    np.testing.assert_array_equal(k.localization.poses[:at], world.localization.poses[:at])
    np.testing.assert_allclose(k.localization.poses[at:], target.poses)
    np.testing.assert_allclose(k.odometry[:at], world.localization.poses[:at], atol=1e-12)
    np.testing.assert_allclose(k.odometry[at, :2], k.odometry[at - 1, :2], atol=1e-12)  # nothing felt
    T_odom = matrix_from_planar(*k.odometry[at:].T)
    T_true = matrix_from_planar(*target.poses.T)
    for i in range(1, len(target), 25):
        np.testing.assert_allclose(
            odometry_increment(T_odom[i - 1], T_odom[i]),
            odometry_increment(T_true[i - 1], T_true[i]),
            atol=1e-9,
        )
    with pytest.raises(ConfigError, match="kidnap target"):
        kidnapped_world(world, at, "attic")
    with pytest.raises(ConfigError, match="kidnap iteration"):
        kidnapped_world(world, 0)


def test_demo_kidnap_reports_recovery(tmp_path, quick_world, capsys):
    out = tmp_path / "runs"
    args = [
        "demo",
        "--quick",
        "--kidnap",
        "30",
        "--iterations",
        "90",
        "--recovery-particles",
        "1000",
        "--out",
        str(out),
        "--cache-dir",
        str(quick_world.map_cache.parent),
    ]
    assert main(args) == 0
    summary = json.loads(((out / "latest").resolve() / "summary.json").read_text())
    kidnap, recovery = summary["kidnap"], summary["recovery"]
    assert kidnap["at_iteration"] == 30 and kidnap["to"] == "bedroom" and summary["iterations"] == 90
    assert recovery["reinitialisations"] >= 1 and recovery["false_alarms"] == 0
    # found again within the project's 50 iterations (measured: 39), and the error stays below 20 cm after
    assert kidnap["recovered_after_iterations"] is not None and kidnap["recovered_after_iterations"] <= 50
    assert recovery["max_particles"] == 1000
    assert summary["config"]["recovery"]["global_particles"] == 1000
    assert "kidnapped to the bedroom at iteration 30" in capsys.readouterr().out


@pytest.mark.parametrize("at", ["0", "100000"])
def test_a_kidnap_off_the_route_is_refused_naming_the_option(tmp_path, quick_world, capsys, at):
    """`demo --kidnap 100000` ended "kidnap iteration: expected 1..141", naming no option."""
    code = main(["demo", "--quick", "--kidnap", at, "--out", str(tmp_path), "--cache-dir",
                 str(quick_world.map_cache.parent), "-q", "--no-plots"])
    err = capsys.readouterr().err
    last = len(quick_world.localization) - 1
    assert code == 2 and err.endswith(f"rgbd-mcl: error: --kidnap {at}: expected an iteration in 1..{last}, "
                                      "within the route\n"), err


@pytest.mark.slow
def test_kidnapped_on_the_quick_route_is_found_within_50_iterations(quick_world):
    options = RunOptions(
        LocalizerConfig(FilterConfig(particles=200), recovery=RecoveryConfig(global_particles=5000)),
        kidnap_at=56,
        iterations=56 + 80,
    )
    _, summary = localize_route(quick_world, options)
    assert summary["recovery"]["false_alarms"] == 0
    after = summary["kidnap"]["recovered_after_iterations"]
    assert after is not None and after <= 50


@pytest.mark.slow
def test_no_false_alarm_on_the_full_route_with_200_particles(tmp_path):
    world = prepare_world(seed=0)  # the default cache: the full map takes minutes to build once
    _, summary = localize_route(
        world, RunOptions(LocalizerConfig(FilterConfig(particles=200), recovery=RecoveryConfig(global_particles=5000)))
    )
    assert summary["iterations"] == len(world.localization)
    assert summary["recovery"]["reinitialisations"] == 0 and summary["recovery"]["injections"] == 0
    assert summary["ate_rmse_m"] < 0.03


def test_demo_help_lists_the_kidnap_options(capsys):
    assert main(["demo", "--help"]) == 0  # main returns the exit status, --help's included
    out = capsys.readouterr().out
    assert "--kidnap [ITERATION]" in out and "(default 40%" in out and "--no-recovery" in out
