"""Calibration: each fit recovers a model it is handed data from, and the command writes a config that
``localize --config`` takes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rgbd_mcl.camera import KINECT_SIGMA_BASE
from rgbd_mcl.datasets.odometry import OdometryNoise, simulate_odometry
from rgbd_mcl.errors import ConfigError, DatasetError
from rgbd_mcl.geometry import matrix_from_planar
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.likelihood import SensorModel
from rgbd_mcl.mcl.motion import MotionNoise
from rgbd_mcl.mcl.state import perturbed_states, state_from_matrix
from rgbd_mcl.pipeline.calibration import (
    CalibrationOptions,
    Residuals,
    best_on_grid,
    calibrate,
    covariance_scaled,
    fit_color_noise,
    fit_motion_scale,
    fit_range_noise,
    frame_scores,
    search_checked,
    search_unchecked,
)
from rgbd_mcl.pipeline.config import localizer_config_from_file
from rgbd_mcl.trajectory import Trajectory
from tests.builders import FakeRoom, route


def maxwell(rng: np.random.Generator, sigma: np.ndarray) -> np.ndarray:
    """Distances of isotropic 3-D Gaussian offsets of ``sigma``."""
    return np.linalg.norm(rng.normal(size=(len(sigma), 3)) * sigma[:, None], axis=1)


def in_ball(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    return radius * rng.random(n) ** (1.0 / 3.0)


def test_range_noise_fit_recovers_the_model_it_was_drawn_from() -> None:
    rng = np.random.default_rng(0)
    n, radius, m, b = 40_000, 0.08, 0.006, 0.002
    z = rng.uniform(0.6, 4.5, n)
    sigma = np.sqrt((KINECT_SIGMA_BASE + b * (z - 0.4) ** 2) ** 2 + m**2)
    d = maxwell(rng, sigma)
    outlier = rng.random(n) < 0.2
    d[outlier] = in_ball(rng, int(outlier.sum()), radius)
    far = rng.random(n) < 0.1  # no map point within the radius at all
    d[far] = np.inf
    d[~far & (d > radius)] = np.inf
    fit = fit_range_noise(Residuals(z, d, np.full(n, np.nan), radius))
    assert fit["map_sigma"] == pytest.approx(m, rel=0.05)
    assert fit["depth_sigma_quadratic"] == pytest.approx(b, rel=0.05)
    assert fit["unexplained"] == pytest.approx(np.mean(far | outlier), abs=0.02)


def test_colour_noise_fit_recovers_its_sigma_under_a_uniform_share() -> None:
    rng = np.random.default_rng(1)
    n = 20_000
    z = np.full(n, 1.0)
    c = maxwell(rng, np.full(n, 0.12))
    wrong = rng.random(n) < 0.15
    c[wrong] = in_ball(rng, int(wrong.sum()), math.sqrt(3.0))
    res = Residuals(z, np.full(n, 0.001), np.minimum(c, math.sqrt(3.0)), 0.08)
    assert fit_color_noise(res, SensorModel()) == pytest.approx(0.12, rel=0.05)


def test_best_on_grid_refines_the_peak_between_grid_points() -> None:
    grid = np.geomspace(1, 100, 21)
    values = -(np.log(grid) - np.log(17.0)) ** 2
    assert best_on_grid(grid, values) == pytest.approx(17.0, rel=1e-6)
    assert best_on_grid(grid, -grid) == 1.0  # at the grid's end: no parabola


def test_the_scoring_rule_picks_the_tempering_that_makes_one_frame_honest() -> None:
    """A frame of N points, each a Gaussian measurement of the pose, whose errors are correlated so
    that together they know only as much as N_eff independent ones: the likelihood's peak is off the truth
    by a draw of the N_eff covariance, and its width is the N-point one. The best score is at N_eff / N."""
    rng = np.random.default_rng(2)
    n_points, n_eff = 400, 25.0
    point_sigma = np.array([0.05, 0.05, 0.04])  # one point's information, x, y, yaw
    truth = matrix_from_planar(1.0, 2.0, 0.3)
    true_state = state_from_matrix(truth, 3)
    scales = [e / n_points for e in np.geomspace(2, 400, 24)]
    scores = []
    for _ in range(40):
        peak = perturbed_states(true_state, (rng.normal(size=3) * point_sigma / math.sqrt(n_eff))[:, None])[:, 0]

        def loglik(states: np.ndarray, peak: np.ndarray = peak) -> np.ndarray:
            e = states - peak[:, None]
            e[2] = (e[2] + np.pi) % (2 * np.pi) - np.pi
            return -0.5 * n_points * np.sum((e / point_sigma[:, None]) ** 2, axis=0)

        _, s = frame_scores(loglik, truth, 3, np.array([0.03, 0.03, 0.03]), 2, 6000, rng, scales)
        scores.append(s)
    best = best_on_grid([s * n_points for s in scales], np.mean(np.concatenate(scores, axis=1), axis=1))
    assert best == pytest.approx(n_eff, rel=0.35)  # importance sampling leans low as the posterior narrows


def test_motion_scale_is_the_odometry_error_in_units_of_the_model() -> None:
    rng = np.random.default_rng(3)
    motion = MotionNoise(trans_floor=0.0, rot_floor=0.0)  # noise proportional to the motion, a few %
    truth = route(1000)
    odom = [truth[0]]
    for a in range(len(truth) - 1):
        u = np.linalg.inv(truth[a]) @ truth[a + 1]
        dx, dy, dyaw = u[0, 3], u[1, 3], math.atan2(u[1, 0], u[0, 0])
        sigma = 2.0 * motion.planar_sigma(np.array([dx, dy, dyaw]))  # twice what the model says
        noisy = matrix_from_planar(dx + sigma[0] * rng.normal(), dy + sigma[1] * rng.normal(),
                                   dyaw + sigma[2] * rng.normal())
        odom.append(odom[-1] @ noisy)
    assert fit_motion_scale(np.stack(odom), truth, motion, planar=True) == pytest.approx(2.0, rel=0.1)


def test_the_covariance_scale_makes_the_best_runs_nees_the_dimension() -> None:
    rows = [{"log_score_mean": 1.0, "nees_mean": 12.0}, {"log_score_mean": 2.0, "nees_mean": 1.5}]
    said: list[str] = []
    assert covariance_scaled(FilterConfig(state="6dof"), rows, said.append).covariance_scale == 0.25
    assert covariance_scaled(FilterConfig(covariance_scale=2.0), rows, said.append).covariance_scale == 1.0
    # runs that measured nothing leave the set's own covariance, and say so
    rows[1]["nees_mean"] = float("nan")
    assert covariance_scaled(FilterConfig(), rows, said.append).covariance_scale == 1.0
    assert "kept as the set's" in said[-1]


def test_calibration_of_a_recording_writes_a_config_localize_reads(tmp_path, room_map) -> None:
    poses = route(12)
    odom = simulate_odometry(Trajectory(0.1 * np.arange(12), poses), OdometryNoise(scale_translation=0.1), seed=4)
    ds = FakeRoom(poses, odometry=odom.poses)
    seen: list[FilterConfig] = []

    def run_filter(config: FilterConfig) -> dict[str, float]:
        seen.append(config)
        score = -config.sensor.effective_points + config.regeneration_sigma[0]  # fewer points, wider process
        return {"log_score_mean": score, "nees_mean": 1.5, "ate_rmse_m": 0.01}  # twice too wide for 3

    options = CalibrationOptions(every=3, points=500, draws=2, samples=200, runs=2)
    result = calibrate(ds, room_map, FilterConfig(particles=50, points=100), T_odom=odom.poses, options=options,
                       run_filter=run_filter)
    sensor = result.config.sensor
    # the room's frames are ray-cast without noise against a 3 cm voxel map: millimetres to a centimetre
    assert 0.001 < sensor.map_sigma < 0.015 and sensor.sigma_color > 0
    assert sensor.outlier == SensorModel().outlier and 0.0 <= result.report["unexplained"] < 0.5
    assert len(seen) == options.runs * (len(options.run_divisors) * len(options.colour_factors)
                                        + len(options.process_factors))
    assert {c.seed for c in seen} == {0, 1}
    # the stand-in runs score fewer effective points higher: the smallest candidate is kept
    assert sensor.effective_points == pytest.approx(min(c.sensor.effective_points for c in seen))
    # ... and a wider process noise: the widest factor, on the motion noise and the kernel's floor together
    scale = result.report["motion"]["scale_of_the_configured_noise"]
    assert result.report["process_runs"][-1]["process_factor"] == max(options.process_factors) > 1
    assert dataclasses.asdict(result.config.motion) == pytest.approx(dataclasses.asdict(MotionNoise().scaled(scale)),
                                                                     rel=1e-3)
    assert result.config.regeneration_sigma == pytest.approx(
        tuple(scale * v for v in FilterConfig().regeneration_sigma), rel=1e-3)

    import yaml

    path = tmp_path / "calibrated.yaml"
    path.write_text(yaml.safe_dump(result.document()))
    read = localizer_config_from_file(path).filter
    assert read.sensor == dataclasses.replace(
        sensor, **{k: round(getattr(sensor, k), 6) for k in (
            "depth_sigma_base", "depth_sigma_quadratic", "map_sigma", "sigma_color", "effective_points")})
    assert read.motion == MotionNoise(**{k: round(v, 6) for k, v in dataclasses.asdict(result.config.motion).items()})
    assert read.regeneration_sigma == tuple(round(v, 6) for v in result.config.regeneration_sigma)
    assert read.covariance_scale == result.config.covariance_scale == 0.5


def test_the_frames_are_read_through_the_bar_given(room_map) -> None:
    # decoding a long recording took minutes with nothing on the screen (calibrate on `sim` looked hung)
    seen: list[int] = []

    def bar(frames, total):
        seen.append(total)
        for frame in frames:
            seen.append(-1)
            yield frame

    calibrate(FakeRoom(route(12)), room_map, FilterConfig(particles=50, points=100), frames_bar=bar,
              options=CalibrationOptions(every=3, points=500, draws=2, samples=200, runs=0))
    assert seen == [12] + [-1] * 12


def test_a_calibration_of_too_few_frames_is_refused(room_map) -> None:
    # --every 1000000 fitted the camera's noise to the first frame alone, and wrote it as a calibration
    poses = route(12)
    with pytest.raises(DatasetError, match="calibration needs 3 frames with ground truth and depth at least; "
                                           "one frame in 6 of 12 gives 2"):
        calibrate(FakeRoom(poses), room_map, FilterConfig(particles=50, points=100),
                  options=CalibrationOptions(every=6, points=500, draws=2, samples=200, runs=0))


def _search_errors(found_from: dict[int, float]):  # type: ignore[no-untyped-def]
    """A stand-in global start: its error falls to 1 cm after 5 frames when sigma_color reaches
    ``found_from[seed]``, else it stays 50 cm off (a look-alike place)."""
    calls: list[FilterConfig] = []

    def run_search(config: FilterConfig) -> list[float]:
        calls.append(config)
        found = config.sensor.sigma_color >= found_from[config.seed] - 1e-12
        return [1.0] * 5 + [0.01 if found else 0.5] * 70

    return run_search, calls


def test_the_search_check_widens_the_colour_noise_until_every_start_finds_the_robot() -> None:
    """The sharpest colour noise tracks best and loses global starts (the simulated robot: 6 of 10)."""
    config = FilterConfig(sensor=SensorModel(sigma_color=0.04))
    run_search, calls = _search_errors({0: 0.08, 1: 0.16, 2: 0.04})
    tracked: list[FilterConfig] = []

    def run_filter(candidate: FilterConfig) -> dict[str, float]:
        tracked.append(candidate)
        return {"log_score_mean": 1.0, "nees_mean": 6.0, "ate_rmse_m": 0.01}

    said: list[str] = []
    options = CalibrationOptions(runs=2, search_runs=3)
    chosen, report, rows = search_checked(config, options, run_search, run_filter, said.append)
    assert report["sigma_color"] == 0.16 and chosen.sensor.sigma_color == pytest.approx(0.16)  # seed 1 needs it
    assert [t["sigma_color"] for t in report["starts"]] == [0.04, 0.08, 0.16]
    # each colour noise is left at its first lost start
    assert [t["found_after"] for t in report["starts"]] == [[None], [5, None], [5, 5, 5]]
    assert [c.seed for c in calls] == [0, 0, 1, 0, 1, 2]
    assert said[:3] == ["calibrate: global starts at sigma_color 0.04: seed 0's did not",
                        "calibrate: global starts at sigma_color 0.08: seed 1's did not",
                        "calibrate: global starts at sigma_color 0.16: all 3 found the robot"]
    # the widened model's own tracking runs, which its covariance is then scaled on
    assert [c.sensor.sigma_color for c in tracked] == [chosen.sensor.sigma_color] * 2
    assert [c.seed for c in tracked] == [0, 1] and rows[0]["nees_mean"] == 6.0
    assert covariance_scaled(chosen, rows, said.append).covariance_scale == 2.0
    # found from every start at once: the model is kept exactly as it is, with no further runs
    run_search, calls = _search_errors({0: 0.0, 1: 0.0, 2: 0.0})
    tracked.clear()
    assert search_checked(config, options, run_search, run_filter, said.append)[::2] == (config, [])
    assert len(calls) == 3 and not tracked
    # found from none: the model tracks, and the report says a search is better run with the defaults
    run_search, calls = _search_errors({0: 1.0, 1: 1.0, 2: 1.0})
    chosen, report, rows = search_checked(config, options, run_search, run_filter, said.append)
    assert (chosen, rows, report["sigma_color"]) == (config, [], None) and len(calls) == 4
    assert "better run with the defaults" in said[-1]


def test_the_search_check_runs_only_where_a_search_can_be_judged() -> None:
    mounted = matrix_from_planar(0.1, 0.0, 0.0)
    run = CalibrationOptions()
    assert search_unchecked(run, print, mounted, 142, odometry=True) is None
    assert search_unchecked(CalibrationOptions(search_runs=0), print, mounted, 142, True) == "not asked for"
    assert search_unchecked(run, None, mounted, 142, True) == "not asked for"
    assert search_unchecked(run, print, mounted, 142, False) == "no odometry"
    assert search_unchecked(run, print, np.eye(4), 142, True).startswith("the camera is the base")
    assert search_unchecked(run, print, mounted, 59, True) == "59 frames; a search needs 60 to be judged"
    with pytest.raises(ConfigError, match="search_runs: expected a whole number >= 0, got -1"):
        CalibrationOptions(search_runs=-1)
