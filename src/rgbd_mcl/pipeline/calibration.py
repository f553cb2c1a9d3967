"""A sensor and motion model fitted to a recording with ground truth: ``rgbd-mcl calibrate``.

Three measurements, each from the data rather than from constants:

- **Range noise.** Every sampled point is put in the map at its frame's true pose and its nearest map
  point found (scipy's cKDTree, not the filter's own index). Within the search radius the distances are
  fitted by maximum likelihood as a mixture: inliers whose offset is an isotropic Gaussian of
  sigma(z) = sqrt((a + b (z - 0.4)^2)^2 + m^2) (the Kinect/Xtion form: a few millimetres at 1 m, growing
  with the square of the range, a the sensor's floor kept at its published value; m the map's voxels and
  the reference's own error), so their distances are Maxwell distributed; outliers uniform in the ball.
  Points with no map point within the radius are outliers too: together they are the share the map does
  not explain, reported but not written into ``outlier``. That field is the likelihood's floor, kept as
  configured: on SUN3D the measured share (29 %) as the floor leaves the filter's covariance twice too
  wide (NEES 2.6-3.4 for 6, against 4.2-5.6 at the default 0.10; README, "Calibrating").
- **Colour noise.** The colour distance of the inliers to their nearest map point, fitted the same way
  (Maxwell plus a uniform share) to give ``sigma_color``.
- **Tempering.** The points of one frame are not independent (neighbouring pixels see the same surface and
  the same map error), so the product of their likelihoods is far too sharp; the filter raises it to the
  power effective_points / |Z'|. That exponent is chosen by a proper scoring rule: around each
  calibration frame a prediction is drawn the way the filter's is (centred off the truth by a draw of its
  own spread), its poses weighted by the tempered likelihood, and the truth scored under the Gaussian of
  their weighted mean and covariance. Too little tempering gives a posterior narrower than its errors,
  too much one that ignores the frame; ``effective_points`` is the exponent of the best mean log score
  on a log grid (its one-frame NEES is reported beside it). Consecutive frames share their map errors
  too, which one frame cannot show: with odometry, the filter is then run over the recording at that
  value, twice it and lower ones (and at the fitted colour noise and wider ones), and the pair whose runs
  give the truth the best mean log score is kept.
- **Process noise**, when odometry is given: the odometry's step errors against the ground truth's steps,
  normalised by the motion model's sigmas, give one scale for the whole MotionNoise (its mean normalised
  squared error is then the number of noise rows) and the resampling kernel's floor with it
  (FilterConfig.process_scaled). An odometry's scale and drift errors add up over steps, which one step
  cannot show, so runs at that scale and wider ones, before the tempering's, keep the one whose runs give
  the truth the best mean log score: the tempering is then chosen under the process noise it will run
  with (chosen after it, under a process noise too small for the set to follow the truth, it came out
  four times too low on a 6-DOF ``sim export``).
- **Search check**, for a camera mounted on a base, with odometry: runs that start at the truth cannot tell
  whether the model finds the robot from a global start, and the sharpest colour noise that tracks best
  may not (on the simulated robot's own recording, 0.038 found it from 6 of 10 starts, the defaults from
  10). Global starts are run with the chosen model, and its colour noise is doubled until every one of
  ten starts finds the robot (below 20 cm within 50 frames, held for 10), up to
  CalibrationOptions.search_factors.
- **Covariance scale**: the runs of the chosen models still report a set wider (or narrower) than its
  errors; the factor that makes their mean NEES the state's dimension becomes ``covariance_scale``, by
  which the localizer multiplies the covariance it reports.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import cKDTree
from scipy.special import erf

from rgbd_mcl._types import F64
from rgbd_mcl.camera import KINECT_SIGMA_BASE, KINECT_SIGMA_Z0, RGBDFrame
from rgbd_mcl.color import color_distance
from rgbd_mcl.datasets.base import Dataset
from rgbd_mcl.errors import ConfigError, DatasetError
from rgbd_mcl.geometry import invert, planar_from_matrix, transform_points
from rgbd_mcl.map.disk_cache import index_cached
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.estimation import estimate
from rgbd_mcl.mcl.filter import MAX_COVARIANCE_SCALE, FilterConfig
from rgbd_mcl.mcl.likelihood import SensorModel, log_likelihood
from rgbd_mcl.mcl.motion import MotionNoise, odometry_increment
from rgbd_mcl.mcl.observation import Observation, sample_observation
from rgbd_mcl.mcl.recovery import RECOVERED_HOLD, recovered_after
from rgbd_mcl.mcl.state import (
    PLANAR_DIM,
    PLANAR_ROWS,
    matrices_from_states,
    perturbed_states,
    state_from_matrix,
)
from rgbd_mcl.pipeline.consistency import tangent_errors

#: Largest colour distance (rgbd_mcl.color.color_distance).
MAX_COLOR_DISTANCE = math.sqrt(3.0)
#: Effective point counts the tempering is searched over (log grid).
EFFECTIVE_POINTS_GRID = tuple(float(v) for v in np.geomspace(0.5, 512.0, 31))


@dataclass(frozen=True)
class CalibrationOptions:
    """How much of the recording is used: every ``every``-th frame with ground truth, ``points`` pixels
    of each for the noise fits, the filter's |Z'| (``config.points``) for the tempering, with ``draws``
    predictions of ``samples`` poses each per frame."""

    every: int = 2
    points: int = 2000
    draws: int = 4
    samples: int = 2000
    #: Spread of the predictions the tempering is judged on (tangent rows; None: 3 cm and 2 degrees).
    prior_sigma: tuple[float, ...] | None = None
    seed: int = 0
    #: Filter runs per candidate process noise and tempering (seeds 0, 1, ...); 0: keep the step fit and
    #: the one-frame value.
    runs: int = 2
    #: Candidates of the tempering's runs: the one-frame tempering divided by these, the fitted colour noise
    #: times these.
    run_divisors: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0, 8.0)
    colour_factors: tuple[float, ...] = (1.0, 1.5, 2.0)
    #: Candidates of the process noise's runs, at the fitted sensor model: the step fit's scale times these.
    process_factors: tuple[float, ...] = (1.0, 1.5, 2.0, 3.0)
    #: Global starts per colour noise of the search check (seeds 0, 1, ...; up to the first that does not
    #: find the robot); 0: no check. On the simulator one start in three or four is lost under the
    #: sharpest colour noise: three starts all found it there.
    search_runs: int = 10
    #: Colour noises the search check tries, in order: the chosen one times these.
    search_factors: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0)

    def __post_init__(self) -> None:
        if not isinstance(self.search_runs, int) or self.search_runs < 0:
            raise ConfigError(f"calibration search_runs: expected a whole number >= 0, got {self.search_runs!r}")
        for name in ("every", "points", "draws", "samples"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ConfigError(f"calibration {name}: expected a whole number >= 1, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Calibration:
    """The fitted models and what they were fitted on; ``config`` is the FilterConfig to localize with."""

    config: FilterConfig
    report: dict[str, Any] = field(default_factory=dict)

    def document(self) -> dict[str, Any]:
        """What ``rgbd-mcl calibrate`` writes: the filter sections ``localize --config`` reads, and the
        measurements behind them (ignored when read back)."""
        sensor = dataclasses.asdict(self.config.sensor)
        keep = ("depth_sigma_base", "depth_sigma_quadratic", "map_sigma", "sigma_color", "effective_points")
        config: dict[str, Any] = {"state": self.config.state, "points": self.config.points,
                                  "sensor": {k: round(float(sensor[k]), 6) for k in keep}}
        if "motion" in self.report:
            config["motion"] = {k: round(float(v), 6) for k, v in dataclasses.asdict(self.config.motion).items()}
            config["regeneration_sigma"] = [round(float(v), 6) for v in self.config.regeneration_sigma]
        if "runs" in self.report:
            config["covariance_scale"] = self.config.covariance_scale
        return {"config": config, "calibration": json.loads(json.dumps(self.report, default=float))}


# ------------------------------------------------------------------------------ residuals at the truth


@dataclass(frozen=True)
class Residuals:
    """Per sampled point: its depth (m), the distance to its nearest map point (inf beyond ``radius``)
    and the colour distance to that point (nan beyond)."""

    depth: F64
    distance: F64
    color: F64
    radius: float


def residuals(
    frames: Iterable[tuple[Observation, F64]], point_map: ColorPointMap, radius: float
) -> Residuals:
    """Nearest-map-point residuals of camera-frame observations at their true camera poses
    ``T_map_camera``."""
    tree = cKDTree(np.asarray(point_map.xyz, np.float64))
    depth, distance, color = [], [], []
    for obs, T_map_camera in frames:
        d, j = tree.query(transform_points(T_map_camera, obs.points.astype(np.float64)),
                          distance_upper_bound=radius)
        near = np.isfinite(d)
        c = np.full(len(d), np.nan)
        c[near] = color_distance(obs.hsv[near], point_map.hsv[j[near]])
        depth.append(obs.points[:, 2].astype(np.float64))
        distance.append(d)
        color.append(c)
    if not depth:
        raise DatasetError("calibration: no frame with ground truth to measure residuals on")
    return Residuals(np.concatenate(depth), np.concatenate(distance), np.concatenate(color), radius)


def _maxwell_mixture_nll(x: F64, sigma: F64, inlier: float, limit: float) -> float:
    """-sum log p(x) of a Maxwell(sigma) share ``inlier`` and a share uniform in a ball of radius ``limit``
    (density 3 x^2 / limit^3), both truncated at ``limit``."""
    s = sigma
    u = limit / (math.sqrt(2.0) * s)
    mass = erf(u) - np.sqrt(2.0 / np.pi) * (limit / s) * np.exp(-0.5 * (limit / s) ** 2)
    maxwell = np.sqrt(2.0 / np.pi) * x**2 / s**3 * np.exp(-0.5 * (x / s) ** 2) / np.maximum(mass, 1e-300)
    uniform = 3.0 * x**2 / limit**3
    return float(-np.sum(np.log(inlier * maxwell + (1.0 - inlier) * uniform + 1e-300)))


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def _sigmoid(v: float) -> float:
    return 1.0 / (1.0 + math.exp(-v))


def fit_range_noise(res: Residuals, base: float = KINECT_SIGMA_BASE) -> dict[str, float]:
    """``map_sigma`` m and ``depth_sigma_quadratic`` b of sigma(z) = sqrt((base + b (z - 0.4)^2)^2 + m^2),
    and the ``unexplained`` share (mixture outliers and points with no map point within the radius)."""
    near = np.isfinite(res.distance) & (res.distance > 0)
    z, d = res.depth[near], res.distance[near]
    if z.size < 100:
        raise DatasetError(f"calibration: only {z.size} points lie within {res.radius} m of the map at the "
                           "ground-truth poses; is the ground truth in the map's frame?")

    def sigma(p: F64) -> F64:
        return np.sqrt((base + math.exp(p[1]) * (z - KINECT_SIGMA_Z0) ** 2) ** 2 + math.exp(p[0]) ** 2)

    def nll(p: F64) -> float:
        return _maxwell_mixture_nll(d, sigma(p), _sigmoid(p[2]), res.radius)

    start = np.array([math.log(0.01), math.log(0.002), _logit(0.8)])
    best = minimize(nll, start, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-3, "maxiter": 4000})
    m, b, inlier = math.exp(best.x[0]), math.exp(best.x[1]), _sigmoid(best.x[2])
    unexplained = 1.0 - inlier * near.sum() / res.distance.size
    return {"map_sigma": m, "depth_sigma_quadratic": b, "depth_sigma_base": base, "unexplained": unexplained}


def fit_color_noise(res: Residuals, sensor: SensorModel) -> float:
    """``sigma_color`` from the colour distances of the points within 2 sigma(z) of their map point."""
    near = np.isfinite(res.distance)
    inside = near & (res.distance <= 2.0 * sensor.depth_sigma(res.depth))
    c = res.color[inside]
    c = c[c > 0]
    if c.size < 100:
        raise DatasetError(f"calibration: only {c.size} inlier points to fit the colour noise on")

    def nll(p: F64) -> float:
        return _maxwell_mixture_nll(c, np.full(c.size, math.exp(p[0])), _sigmoid(p[1]), MAX_COLOR_DISTANCE)

    best = minimize(nll, np.array([math.log(0.1), _logit(0.9)]), method="Nelder-Mead",
                    options={"xatol": 1e-4, "fatol": 1e-3})
    return math.exp(best.x[0])


def range_table(res: Residuals, sensor: SensorModel, edges: Sequence[float] = (0.5, 1, 1.5, 2, 2.5, 3, 4, 6)
                ) -> list[dict[str, Any]]:
    """Per range band: the points, the median distance to the map of those within 2 sigma and the fitted
    sigma there (a Maxwell's median is 1.538 sigma), so the fit can be read against the data."""
    rows = []
    sigma = sensor.depth_sigma(res.depth)
    inside = res.distance <= 2.0 * sigma
    for lo, hi in itertools.pairwise(edges):
        band = (res.depth >= lo) & (res.depth < hi)
        near = band & inside
        if near.sum() < 30:
            continue
        rows.append({"range_m": [lo, hi], "points": int(band.sum()),
                     "median_distance_m": round(float(np.median(res.distance[near])), 5),
                     "model_sigma_m": round(float(np.median(sigma[near])), 5)})
    return rows


# ----------------------------------------------------------------------------------------- tempering


def default_prior_sigma(dim: int) -> F64:
    if dim == PLANAR_DIM:
        return np.array([0.03, 0.03, np.deg2rad(2.0)])
    return np.array([0.03, 0.03, 0.03] + [np.deg2rad(2.0)] * 3)


def frame_scores(
    loglik: Callable[[F64], F64], T_map_base_true: F64, dim: int, prior_sigma: F64, draws: int, samples: int,
    rng: np.random.Generator, effective_scale: Sequence[float],
) -> tuple[F64, F64]:
    """NEES and Gaussian log score, each (len(effective_scale), draws), of the one-frame posterior
    against the truth, for each tempering exponent in ``effective_scale``: ``draws`` predictions centred
    a draw of ``prior_sigma`` off the truth, ``samples`` poses each, weighted by exp(scale * loglik)."""
    truth = state_from_matrix(T_map_base_true, dim)
    rows = list(PLANAR_ROWS) if dim == PLANAR_DIM else list(range(6))
    nees = np.full((len(effective_scale), draws), math.inf)
    score = np.full((len(effective_scale), draws), -math.inf)
    for k in range(draws):
        centre = perturbed_states(truth, (rng.normal(size=dim) * prior_sigma)[:, None])[:, 0]
        states = perturbed_states(centre, rng.normal(size=(dim, samples)) * prior_sigma[:, None])
        ll = loglik(states)
        for i, scale in enumerate(effective_scale):
            est = estimate(states, scale * ll, radius=1.0, angle=1.0)
            T_est = matrices_from_states(est.state[:, None])
            e = tangent_errors(T_est, T_map_base_true[None])[0][rows]
            sign, logdet = np.linalg.slogdet(est.covariance)
            if sign <= 0:
                continue  # a collapsed posterior: infinitely sure, scored as infinitely wrong
            nees[i, k] = float(e @ np.linalg.solve(est.covariance, e))
            score[i, k] = -0.5 * (nees[i, k] + logdet + dim * math.log(2.0 * math.pi))
    return nees, score


def best_on_grid(grid: Sequence[float], values: Sequence[float]) -> float:
    """The grid value of the largest of ``values``, refined by a parabola through it and its neighbours
    in log(grid)."""
    g, v = np.log(np.asarray(grid, np.float64)), np.asarray(values, np.float64)
    i = int(np.argmax(v))
    if 0 < i < len(v) - 1 and np.isfinite(v[i - 1 : i + 2]).all():
        denom = v[i - 1] - 2.0 * v[i] + v[i + 1]
        if denom < 0:
            shift = 0.5 * (v[i - 1] - v[i + 1]) / denom
            return float(math.exp(g[i] + shift * (g[i + 1] - g[i])))
    return float(grid[i])


# --------------------------------------------------------------------------------------------- motion


def fit_motion_scale(T_odom: F64, T_true: F64, motion: MotionNoise, planar: bool) -> float:
    """One factor for all of ``motion`` such that the odometry's step errors against the truth's steps,
    divided by the model's sigmas, have unit variance per noise row."""
    terms = []
    for a in range(len(T_odom) - 1):
        if not (np.isfinite(T_true[a]).all() and np.isfinite(T_true[a + 1]).all()):
            continue
        u_odom = odometry_increment(T_odom[a], T_odom[a + 1])
        u_true = odometry_increment(T_true[a], T_true[a + 1])
        e = tangent_errors(u_odom[None], u_true[None])[0]
        if planar:
            e, sigma = e[list(PLANAR_ROWS)], motion.planar_sigma(planar_from_matrix(u_odom))
        else:
            sigma = motion.full_sigma(u_odom)
        terms.append(np.mean((e / sigma) ** 2))
    if not terms:
        raise DatasetError("calibration: no two consecutive frames with ground truth to compare odometry steps on")
    return math.sqrt(float(np.mean(terms)))


# ------------------------------------------------------------------------------------------ the whole


#: Fewest frames a calibration fits: one frame's residuals are one pose's error, not the camera's noise.
MIN_FRAMES = 3
#: A global start has found the robot when recovered_after says so within its first SEARCH_WITHIN frames
#: (benchmarks/bench_global.py's target); a recording shorter than that and the hold cannot show it.
SEARCH_WITHIN = 50


def calibrate(
    dataset: Dataset,
    point_map: ColorPointMap,
    config: FilterConfig | None = None,
    *,
    T_odom: F64 | None = None,
    options: CalibrationOptions | None = None,
    index: str = "grid",
    max_depth: float | None = None,
    run_filter: Callable[[FilterConfig], dict[str, Any]] | None = None,
    run_search: Callable[[FilterConfig], Sequence[float]] | None = None,
    progress: Callable[[str], None] | None = None,
    frames_bar: Callable[[Iterator[RGBDFrame], int], Iterable[RGBDFrame]] | None = None,
) -> Calibration:
    """Fit ``config``'s sensor model (and, with odometry ``T_odom`` (n, 4, 4), its motion noise and the
    tempering over whole runs, ``run_filter(config)`` returning a run's summary) to ``dataset``, whose
    ground truth must be in ``point_map``'s frame. ``run_search(config)``: a global start's position
    errors per frame, for the search check. ``progress`` hears each stage's result; ``frames_bar``
    wraps the reading of the frames (a progress bar: decoding a long recording takes minutes)."""
    config = config or FilterConfig()
    options = options or CalibrationOptions()
    say = progress or (lambda _text: None)
    gt = dataset.groundtruth()
    if gt is None:
        raise DatasetError(f"{dataset.name}: calibration needs ground truth (--groundtruth)")
    gt = np.asarray(gt, np.float64)
    T_bc = np.asarray(dataset.T_base_camera, np.float64)
    use = [i for i in range(0, len(dataset), options.every) if np.isfinite(gt[i]).all()]
    wanted = set(use)
    rng = np.random.default_rng([options.seed, 0xCA1])
    dense: list[tuple[Observation, F64]] = []
    filter_points: list[Observation] = []
    frames = dataset.frames() if frames_bar is None else frames_bar(dataset.frames(), len(dataset))
    for i, frame in enumerate(frames):
        if i not in wanted:
            continue
        obs = sample_observation(frame.depth, frame.rgb, dataset.intrinsics, options.points, rng,
                                 max_depth=max_depth)
        if len(obs) == 0:
            continue
        dense.append((obs, gt[i] @ T_bc))
        filter_points.append(obs.subset(min(config.points, len(obs)), rng))
    if len(dense) < MIN_FRAMES:
        raise DatasetError(f"{dataset.name}: calibration needs {MIN_FRAMES} frames with ground truth and depth at "
                           f"least; one frame in {options.every} of {len(dataset)} gives {len(dense)}")
    say(f"calibrate: {len(dense)} frames, {sum(len(o) for o, _ in dense):,} points")
    res = residuals(dense, point_map, config.sensor.radius)
    noise = fit_range_noise(res, config.sensor.depth_sigma_base)
    unexplained = noise["unexplained"]
    sensor = dataclasses.replace(config.sensor, map_sigma=noise["map_sigma"],
                                 depth_sigma_quadratic=noise["depth_sigma_quadratic"])
    sensor = dataclasses.replace(sensor, sigma_color=fit_color_noise(res, sensor)) if sensor.use_color else sensor
    say(f"calibrate: range noise m = {100 * sensor.map_sigma:.2f} cm, b = {1000 * sensor.depth_sigma_quadratic:.2f} "
        f"mm/m^2, {100 * unexplained:.0f} % of points unexplained by the map, sigma_color {sensor.sigma_color:.3f}")

    idx = index_cached(index, point_map, sensor.radius)
    prior = (default_prior_sigma(config.dim) if options.prior_sigma is None
             else np.asarray(options.prior_sigma, np.float64))
    if prior.shape != (config.dim,):
        raise ConfigError(f"prior_sigma: expected {config.dim} values, got {prior.size}")
    nees, scores = [], []
    for (_, T_map_camera), obs in zip(dense, filter_points, strict=True):
        def loglik(states: F64, obs: Observation = obs) -> F64:
            return log_likelihood(idx, sensor, T_bc, obs, np.ascontiguousarray(states))

        scales = [ep / len(obs) for ep in EFFECTIVE_POINTS_GRID]
        n, s = frame_scores(loglik, T_map_camera @ invert(T_bc), config.dim, prior, options.draws,
                            options.samples, rng, scales)
        nees.append(n)
        scores.append(s)
    mean_nees = np.mean(np.minimum(np.concatenate(nees, axis=1), 1e6), axis=1)  # (grid,) over frames x draws
    mean_score = np.mean(np.concatenate(scores, axis=1), axis=1)
    effective = best_on_grid(EFFECTIVE_POINTS_GRID, mean_score)
    sensor = dataclasses.replace(sensor, effective_points=effective)
    at = int(np.argmin(np.abs(np.log(np.asarray(EFFECTIVE_POINTS_GRID) / effective))))
    say(f"calibrate: effective points {effective:.1f} of {config.points} (one-frame NEES there "
        f"{mean_nees[at]:.1f}, {config.dim} expected)")

    report: dict[str, Any] = {
        "recording": dataset.name,
        "frames": len(dense),
        "points": int(res.depth.size),
        "within_radius": round(float(np.mean(np.isfinite(res.distance))), 4),
        "unexplained": round(unexplained, 4),
        "range_noise": range_table(res, sensor),
        "tempering": {"prior_sigma": [round(float(v), 5) for v in prior], "draws_per_frame": options.draws,
                      "samples_per_draw": options.samples,
                      "effective_points": [round(v, 3) for v in EFFECTIVE_POINTS_GRID],
                      "mean_log_score": [round(float(v), 3) for v in mean_score],
                      "mean_nees": [round(float(v), 3) for v in mean_nees], "expected_nees": config.dim},
    }
    calibrated = dataclasses.replace(config, sensor=sensor)
    if T_odom is not None:
        scale = fit_motion_scale(np.asarray(T_odom, np.float64), gt, config.motion, config.dim == PLANAR_DIM)
        calibrated = calibrated.process_scaled(scale)
        report["motion"] = {"step_fit": round(scale, 4), "scale_of_the_configured_noise": round(scale, 4)}
        say(f"calibrate: motion noise x {scale:.2f} of the configured one")
    if run_filter is not None and options.runs > 0:
        if T_odom is not None:
            calibrated, factor, report["process_runs"] = process_over_runs(calibrated, options, run_filter, say)
            report["motion"]["scale_of_the_configured_noise"] = round(scale * factor, 4)
        calibrated, report["runs"] = tempering_over_runs(calibrated, options, run_filter, say)
        rows = report["runs"]
        why_not = search_unchecked(options, run_search, T_bc, len(dataset), T_odom is not None)
        if why_not is None:
            calibrated, report["search"], widened = search_checked(calibrated, options, run_search, run_filter, say)
            rows = widened or rows
        else:
            report["search"] = {"checked": False, "why": why_not}
            say(f"calibrate: global starts not checked: {why_not}")
        calibrated = covariance_scaled(calibrated, rows, say)
    return Calibration(calibrated, report)


def tempering_over_runs(
    config: FilterConfig, options: CalibrationOptions, run_filter: Callable[[FilterConfig], dict[str, Any]],
    say: Callable[[str], None],
) -> tuple[FilterConfig, list[dict[str, Any]]]:
    """``config`` with the colour noise and effective point count whose filter runs (``run_filter(config)``
    -> a run summary) give the truth the best mean log score (rgbd_mcl.pipeline.consistency): the fitted
    colour noise and wider ones (a point matches the best of k neighbours, so colour may disagree more
    than at its nearest), the one-frame tempering, twice it and lower ones."""
    fitted = config.sensor
    colours = [fitted.sigma_color * f for f in options.colour_factors] if fitted.use_color else [fitted.sigma_color]
    candidates = [({"sigma_color": round(c, 4), "effective_points": round(fitted.effective_points / d, 3)},
                   dataclasses.replace(config, sensor=dataclasses.replace(
                       fitted, sigma_color=c, effective_points=fitted.effective_points / d)))
                  for c in colours for d in options.run_divisors]
    best, rows = best_over_runs(candidates, options.runs, run_filter, say)
    return candidates[best][1], rows


def process_over_runs(
    config: FilterConfig, options: CalibrationOptions, run_filter: Callable[[FilterConfig], dict[str, Any]],
    say: Callable[[str], None],
) -> tuple[FilterConfig, float, list[dict[str, Any]]]:
    """``config`` with its process noise (FilterConfig.process_scaled) times the factor whose runs give the
    truth the best mean log score, and that factor. The step fit counts the odometry's errors one step at
    a time, but its scale and drift errors add up over steps, and the resampling kernel's floor spreads
    the set too: only runs show how wide the process noise must be for the set to cover the truth."""
    candidates = [({"process_factor": f}, config.process_scaled(f)) for f in options.process_factors]
    best, rows = best_over_runs(candidates, options.runs, run_filter, say)
    return candidates[best][1], options.process_factors[best], rows


def search_unchecked(options: CalibrationOptions, run_search: Callable[..., Any] | None, T_base_camera: F64,
                     frames: int, odometry: bool) -> str | None:
    """Why the search check cannot run here, or None when it can."""
    if options.search_runs == 0 or run_search is None:
        return "not asked for"
    if not odometry:
        return "no odometry"
    if np.allclose(T_base_camera, np.eye(4)):  # a search puts the base on the floor: the camera would be there
        return "the camera is the base (a hand-held camera; give the mount of a robot's one)"
    if frames < SEARCH_WITHIN + RECOVERED_HOLD:
        return f"{frames} frames; a search needs {SEARCH_WITHIN + RECOVERED_HOLD} to be judged"
    return None


def _found_within(after: int | None) -> bool:
    """A global start found the robot within SEARCH_WITHIN frames (``after``: recovered_after's)."""
    return after is not None and after <= SEARCH_WITHIN


def search_checked(
    config: FilterConfig, options: CalibrationOptions, run_search: Callable[[FilterConfig], Sequence[float]],
    run_filter: Callable[[FilterConfig], dict[str, Any]], say: Callable[[str], None],
) -> tuple[FilterConfig, dict[str, Any], list[dict[str, Any]]]:
    """``config`` with the first colour noise of ``options.search_factors`` (times its own) from which every
    one of ``options.search_runs`` global starts finds the robot (``config`` itself when none does), what
    was tried, and the tracking runs of a widened model (empty when it is not widened): its covariance is
    then scaled on its own runs."""
    tried = []
    for factor in options.search_factors:
        candidate = dataclasses.replace(config, sensor=dataclasses.replace(
            config.sensor, sigma_color=config.sensor.sigma_color * factor))
        found: list[int | None] = []
        for k in range(options.search_runs):  # up to the first start that does not find the robot
            found.append(recovered_after(run_search(dataclasses.replace(candidate, seed=candidate.seed + k)), 0))
            if not _found_within(found[-1]):
                break
        every = len(found) == options.search_runs and _found_within(found[-1])
        colour = round(candidate.sensor.sigma_color, 4)
        tried.append({"sigma_color": colour, "found_after": found, "every_start": every})
        say(f"calibrate: global starts at sigma_color {colour:g}: " + (
            f"all {len(found)} found the robot" if every else f"seed {candidate.seed + len(found) - 1}'s did not"))
        if every:
            break
    else:
        say("calibrate: no colour noise tried found the robot from every global start: this model tracks, "
            "and a global search is better run with the defaults")
        return config, {"checked": True, "starts": tried, "sigma_color": None}, []
    report = {"checked": True, "starts": tried, "sigma_color": tried[-1]["sigma_color"]}
    if candidate == config:
        return config, report, []
    _, rows = best_over_runs([({"sigma_color": tried[-1]["sigma_color"]}, candidate)], options.runs, run_filter, say)
    report["tracking_runs"] = rows
    return candidate, report, rows


def covariance_scaled(config: FilterConfig, rows: Sequence[dict[str, Any]],
                      say: Callable[[str], None]) -> FilterConfig:
    """``config`` reporting its covariance times the factor that gives the best of ``rows`` (the runs'
    means, at ``config``) a mean NEES of the state's dimension: the set of the best log score is wider
    than its errors (on ``sim export`` recordings, NEES 1.7-2.6 for 3 and 6), and what the localizer
    publishes should say how far off it is."""
    nees = rows[int(np.argmax([r["log_score_mean"] for r in rows]))]["nees_mean"]
    if not (math.isfinite(nees) and nees > 0):
        say(f"calibrate: covariance kept as the set's (the runs' NEES is {nees})")
        return config
    scale = float(np.clip(config.covariance_scale * nees / config.dim, 1.0 / MAX_COVARIANCE_SCALE, MAX_COVARIANCE_SCALE))
    say(f"calibrate: covariance x {scale:.2f} (the runs' NEES {nees:.2f} for {config.dim})")
    return dataclasses.replace(config, covariance_scale=round(scale, 4))


def best_over_runs(
    candidates: Sequence[tuple[dict[str, Any], FilterConfig]], runs: int,
    run_filter: Callable[[FilterConfig], dict[str, Any]], say: Callable[[str], None],
) -> tuple[int, list[dict[str, Any]]]:
    """Which candidate's ``runs`` filter runs (seeds from its own) give the truth the best mean log score,
    and per candidate its fields and the runs' mean figures."""
    rows = []
    for fields_, candidate in candidates:
        summaries = [run_filter(dataclasses.replace(candidate, seed=candidate.seed + k)) for k in range(runs)]
        row = {**fields_, **{key: float(np.mean([s[key] for s in summaries]))
                             for key in ("log_score_mean", "nees_mean", "ate_rmse_m")}}
        rows.append(row)
        say(f"calibrate: {', '.join(f'{k} {v:g}' for k, v in fields_.items())}: log score "
            f"{row['log_score_mean']:7.2f}, NEES {row['nees_mean']:6.2f}, ATE {100 * row['ate_rmse_m']:.2f} cm")
    best = int(np.argmax([r["log_score_mean"] for r in rows]))
    say(f"calibrate: {', '.join(f'{k} {v:g}' for k, v in candidates[best][0].items())} (the runs' best log score)")
    return best, rows
