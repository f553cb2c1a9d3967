"""The Monte Carlo localization loop (paper sec. III-B): predict, correct, estimate, resample.

No I/O and no threads of its own: prediction, correction and the regeneration noise are compiled
kernels over particle ranges, handed to an executor (rgbd_mcl.mcl.executor; threaded ones in
rgbd_mcl.parallel), one dispatch per phase; the estimate and the resampling's sort and copies, which need
the whole set, are one compiled call each. Every random draw is keyed by (seed, iteration, phase,
particle), so the trajectory is the same for any executor and thread count.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np

from rgbd_mcl._limits import MAX_POINTS, MAX_SEED, PARTICLE_LIMIT, max_particles
from rgbd_mcl._types import F64, I64
from rgbd_mcl._validate import check_field_types, check_range, shown
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.free_space import FreeSpace
from rgbd_mcl.map.index import NeighbourIndex
from rgbd_mcl.mcl._random import drawn, generator, stream_key
from rgbd_mcl.mcl.adaptation import AdaptationState, MotionAdaptation
from rgbd_mcl.mcl.annealing import Annealing
from rgbd_mcl.mcl.estimation import (
    Estimate,
    effective_sample_size,
    estimate,
    normalised_weights,
    point_likelihood,
)
from rgbd_mcl.mcl.executor import Executor, SerialExecutor
from rgbd_mcl.mcl.kld import KLDConfig, kld_particle_count
from rgbd_mcl.mcl.likelihood import SensorModel, likelihood_call
from rgbd_mcl.mcl.motion import MotionNoise, prediction_call
from rgbd_mcl.mcl.observation import Observation
from rgbd_mcl.mcl.resampling import (
    RESAMPLING_NAMES,
    jitter_call,
    paper_parents,
    paper_resampled,
    systematic_resampled,
)
from rgbd_mcl.mcl.state import (
    FULL_DIM,
    PLANAR_DIM,
    level_states,
    perturbed_states,
    rows_of,
    state_from_matrix,
)

PHASES = ("predict", "correct", "estimate", "resample")
_PREDICT, _RESAMPLE, _INIT, _WIDER, _SIDEWAYS = 0x9D, 0x5A, 0x1A, 0x3D, 0x5D


@dataclass(frozen=True)
class FilterConfig:
    """What the filter does; every field is written to a run's summary."""

    particles: int = 200
    points: int = 300
    state: Literal["planar", "6dof"] = "planar"
    #: "systematic" (default): importance resampling, so the weights, and with them the odometry's prior,
    #: carry from frame to frame and the particle spread is the posterior's; "paper": the paper's
    #: rank-based keep-the-best-half, which discards the weights' values and follows each frame's best fit.
    resampling: Literal["paper", "systematic"] = "systematic"
    motion: MotionNoise = field(default_factory=MotionNoise)
    sensor: SensorModel = field(default_factory=SensorModel)
    #: Least noise on the copies a resampling makes (the paper's regenerated half; systematic's repeated
    #: copies, otherwise jittered by kernel_bandwidth times the posterior's spread): metres and radians,
    #: per tangent row (x, y, yaw; or x, y, z and a rotation vector in the base frame).
    regeneration_sigma: tuple[float, ...] = (0.01, 0.01, 0.005)
    #: The covariance the localizer reports is the particle set's times this. The process noise that
    #: tracks best leaves the set wider than its errors (on the simulator, more than twice), so
    #: ``rgbd-mcl calibrate`` measures the factor that makes the mean NEES of its runs the state's
    #: dimension; the filter's own kernel keeps the set's spread.
    covariance_scale: float = 1.0
    seed: int = 0
    #: Adaptive particle counts (KLD sampling) between its bounds; None: always ``particles``, which is
    #: also the count of tracking initialisations.
    adaptive: KLDConfig | None = None
    #: Motion noise widened while the camera disagrees with the odometry (rgbd_mcl.mcl.adaptation);
    #: None: the configured noise on every frame.
    motion_adaptation: MotionAdaptation | None = field(default_factory=MotionAdaptation)
    #: The likelihood flattened after a global spread (a global start, a recovery's re-initialisation) and
    #: sharpened correction by correction (rgbd_mcl.mcl.annealing); None: the tracking one from the first.
    annealing: Annealing | None = field(default_factory=Annealing)

    def __post_init__(self) -> None:
        check_field_types(self, "config")
        check_range("particles", self.particles, 4, max_particles(),
                    why=f" ({PARTICLE_LIMIT})")
        check_range("points", self.points, 1, MAX_POINTS)
        check_range("seed", self.seed, 0, MAX_SEED)
        check_range("covariance_scale", self.covariance_scale, 1.0 / MAX_COVARIANCE_SCALE, MAX_COVARIANCE_SCALE)
        for key, cls in (("motion", MotionNoise), ("sensor", SensorModel)):
            if not isinstance(getattr(self, key), cls):
                raise ConfigError(f"{key}: expected a {cls.__name__} (an object of its fields), "
                                  f"got {getattr(self, key)!r}")
        if self.state not in ("planar", "6dof"):
            raise ConfigError(f"state: expected 'planar' or '6dof', got {self.state!r}")
        if self.resampling not in RESAMPLING_NAMES:
            raise ConfigError(f"resampling: expected one of {RESAMPLING_NAMES}, got {self.resampling!r}")
        optional: tuple[tuple[str, type], ...] = (("adaptive", KLDConfig), ("motion_adaptation", MotionAdaptation),
                                                  ("annealing", Annealing))
        for key, kind in optional:
            value = getattr(self, key)
            if value is not None and not isinstance(value, kind):
                article = "an" if kind.__name__[0] in "AEIOU" else "a"
                raise ConfigError(f"{key}: expected {article} {kind.__name__} or None, got {type(value).__name__}")
        check_regeneration_sigma("regeneration_sigma", self.regeneration_sigma)

    @property
    def dim(self) -> int:
        """Tangent dimensions of the state (3 or 6): the length of every sigma and covariance."""
        return PLANAR_DIM if self.state == "planar" else FULL_DIM

    @property
    def rows(self) -> int:
        """Rows of the state array (3, or 7 for the 6-DOF position and quaternion)."""
        return rows_of(self.dim)

    def process_scaled(self, factor: float) -> FilterConfig:
        """The process noise times ``factor``: the motion noise and the resampling kernel's floor, the two
        sources of spread between corrections (calibrate's fit to the odometry, then its runs). Scaling the
        motion noise alone leaves the kernel's floor setting the width of a tight set."""
        return dataclasses.replace(self, motion=self.motion.scaled(factor),
                                   regeneration_sigma=tuple(float(v) * factor for v in self.regeneration_sigma))

    def regeneration(self) -> F64:
        sigma = np.asarray(self.regeneration_sigma, float)
        if sigma.size == self.dim:
            return sigma
        if self.dim == 6:  # planar values given for a 6-DOF state: z like x, roll and pitch like yaw
            return np.array([sigma[0], sigma[1], sigma[0], sigma[2], sigma[2], sigma[2]])
        return sigma[[0, 1, 5]]


#: Widest factor on the reported covariance, either way: a hundred times in variance, ten in sigma.
MAX_COVARIANCE_SCALE = 100.0
#: Largest regeneration noise per row: metres of translation, radians of rotation (a half turn).
MAX_REGENERATION = {"m": 10.0, "rad": math.pi}


def check_regeneration_sigma(what: str, sigma: Any) -> None:
    """3 (x, y, yaw) or 6 (x, y, z, rotation vector) standard deviations, each >= 0 and at most
    MAX_REGENERATION for its unit, or a ConfigError naming ``what``."""
    units = {3: ("m", "m", "rad"), 6: ("m", "m", "m", "rad", "rad", "rad")}.get(len(sigma) if isinstance(
        sigma, tuple | list) else 0)
    if units is None or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                                and 0 <= v <= MAX_REGENERATION[u] for v, u in zip(sigma, units, strict=True)):
        raise ConfigError(f"{what}: expected 3 (planar: m, m, rad) or 6 (6-DOF: m x3, rad x3) values >= 0, at "
                          f"most {MAX_REGENERATION['m']:g} m and {MAX_REGENERATION['rad']:.4g} rad, got {sigma!r}")


def filter_config_from_dict(data: Mapping[str, Any]) -> FilterConfig:
    """A FilterConfig from plain values, as the ``config`` of a run's summary.json holds them: the
    FilterConfig fields, with ``motion``, ``sensor``, ``adaptive``, ``motion_adaptation`` and ``annealing``
    as dicts of MotionNoise, SensorModel, KLDConfig, MotionAdaptation and Annealing fields (the last three
    may be null).
    Missing fields keep their defaults; unknown ones are errors."""
    values = dict(data)
    nested = {"motion": MotionNoise, "sensor": SensorModel, "adaptive": KLDConfig,
              "motion_adaptation": MotionAdaptation, "annealing": Annealing}
    for key, cls in nested.items():
        if key in values and isinstance(values[key], Mapping):
            values[key] = _dataclass_from(cls, values[key], key)
    if isinstance(values.get("regeneration_sigma"), list):
        values["regeneration_sigma"] = tuple(values["regeneration_sigma"])
    config: FilterConfig = _dataclass_from(FilterConfig, values, "filter config")
    return config


def _dataclass_from(cls: Any, values: Mapping[str, Any], what: str) -> Any:
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(shown(k) for k in set(values) - names)
    if unknown:
        raise ConfigError(
            f"{what}: unknown field(s) {', '.join(unknown)}; expected some of {', '.join(sorted(names))}"
        )
    try:
        return cls(**values)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{what}: {e}") from e


def kernel_bandwidth(n: int, dim: int) -> float:
    """Silverman's rule h = (4 / (n (d + 2)))^(1 / (d + 4)): the Gaussian kernel, in units of the
    posterior's spread, that regularises a resampled set (Musso, Oudjane, Le Gland 2001)."""
    return float((4.0 / (n * (dim + 2))) ** (1.0 / (dim + 4)))


class StepHook(Protocol):
    """Called at the end of every step with the localizer and the step's estimate, after resampling;
    it may replace particles (rgbd_mcl.mcl.recovery)."""

    def __call__(self, localizer: ParticleFilter, estimate: Estimate, /) -> None: ...


class ParticleFilter:
    """The particle filter over ``index``'s map for a camera mounted at T_base_camera (4, 4): the particle set
    and its four phases. rgbd_mcl.mcl.localizer.Localizer, the streaming API, drives one per run."""

    def __init__(
        self, index: NeighbourIndex, T_base_camera: F64, config: FilterConfig | None = None,
        executor: Executor | None = None,
    ) -> None:
        self.index = index
        self.T_base_camera = np.ascontiguousarray(T_base_camera, np.float64)
        self.config = config or FilterConfig()
        self.executor: Executor = executor or SerialExecutor()
        n = self.config.particles
        self.states = np.zeros((self.config.rows, n))
        if self.config.dim == FULL_DIM:
            self.states[6] = 1.0  # identity quaternions until an initialisation
        self._reset_weights()
        self.iteration = 0
        self.timings_ms: dict[str, float] = dict.fromkeys(PHASES, 0.0)
        #: Per particle, the mean log-likelihood per observed point of this iteration's correction (raw,
        #: untempered, so comparable across |Z'|); None when the iteration only predicted.
        self.point_log_likelihood: F64 | None = None
        #: Optional hook at the end of each step (failure recovery); counted in the resample phase.
        self.after_step: StepHook | None = None
        #: Effective sample size 1 / sum(w_i^2) of the normalised weights the last estimate saw (before
        #: resampling): near N when the observation hardly told particles apart, near 1 when one dominates.
        self.ess = float(n)
        self._weighted: tuple[F64, F64] = (self.states, self.log_weights)
        adaptation = self.config.motion_adaptation
        #: Motion adaptation's running state (None without it).
        self.adaptation = None if adaptation is None else AdaptationState(adaptation)
        #: Whether the last step's motion noise was the wide mixture.
        self.widened = False
        #: Corrections since the set was spread over the map (anneal) while they are annealed; None after.
        self.annealed: int | None = None

    # -- initial distributions ---------------------------------------------------------------------
    def init_tracking(self, T_world_base: F64, sigma: F64 | None = None) -> None:
        """Particles around a known pose (tracking), Gaussian with per-tangent-row ``sigma`` (default 5 cm,
        3 deg; a 6-DOF state's rotation noise is a rotation vector in the base frame)."""
        dim = self.config.dim
        start = state_from_matrix(T_world_base, dim)
        if sigma is None:
            sigma = np.array([0.05, 0.05, np.deg2rad(3)]) if dim == 3 else np.array(
                [0.05, 0.05, 0.02] + [np.deg2rad(2)] * 3)
        rng = generator(self.config.seed, _INIT)
        shape = (dim, self.config.particles)  # not states.shape: a recovery may have resized the set
        noise = rng.normal(size=shape) * np.asarray(sigma)[:, None]
        self.states = perturbed_states(start, noise)
        self._reset_weights()
        self._restart_adaptation()
        self.annealed = None

    def init_global(self, free_space: FreeSpace, particles: int | None = None) -> None:
        """``particles`` uniform over the free floor and over yaw (global localization); by default the
        configured count, or KLD sampling's maximum, which it shrinks from as the set converges. A 6-DOF state is a ground robot's: its base stands level on the floor (z the floor
        height, roll = pitch = 0), so the camera's height and tilt come from T_base_camera."""
        rng = generator(self.config.seed, _INIT)
        adaptive = self.config.adaptive
        n = particles or (self.config.particles if adaptive is None else adaptive.max_particles)
        xy = free_space.sample(n, rng)
        yaw = rng.uniform(-np.pi, np.pi, n)
        if self.config.dim == PLANAR_DIM:
            self.set_particles(np.vstack([xy.T, yaw]))
        else:
            self.set_particles(level_states(xy, yaw, free_space.floor_z))
        self.anneal()

    def anneal(self) -> None:
        """The set was just spread over the map (a global start, a recovery's re-initialisation): its next
        corrections use the annealed likelihood (``config.annealing``; none when that is None)."""
        self.annealed = None if self.config.annealing is None else 0

    def _reset_weights(self) -> None:
        n = self.states.shape[1]
        self.log_weights = np.full(n, -np.log(n))
        self._resampled = True

    def inject(self, states: F64, indices: I64) -> None:
        """Overwrite particles ``indices`` with ``states`` (D, k), weights uniform: failure recovery's
        global draws (rgbd_mcl.mcl.recovery)."""
        states = np.asarray(states, np.float64)
        if states.shape != (self.config.rows, len(indices)):
            raise ConfigError(f"inject: expected states of shape ({self.config.rows}, {len(indices)}), "
                              f"got {states.shape}")
        self.states[:, indices] = states
        self._reset_weights()

    def set_particles(self, states: F64) -> None:
        """Replace the whole set by ``states`` (D, n), any n >= 4, weights uniform: a re-initialisation
        may spread more particles than tracking needs and shrink back later."""
        states = np.asarray(states, np.float64)
        if states.ndim != 2 or states.shape[0] != self.config.rows or states.shape[1] < 4:
            raise ConfigError(f"set_particles: expected states of shape ({self.config.rows}, n >= 4), "
                              f"got {states.shape}")
        self.states = np.ascontiguousarray(states)
        self._reset_weights()
        self._restart_adaptation()

    def _restart_adaptation(self) -> None:
        """A new initial distribution: its first fits say nothing of the odometry."""
        if self.adaptation is not None:
            self.adaptation.reset()

    # -- the three phases --------------------------------------------------------------------------
    def predict(self, T_u: F64, widen: float = 1.0, along: str = "travel", stream: int = _PREDICT) -> None:
        """s_t = s_{t-1} * u_t with noise (eq. 5-6); T_u (4, 4) is the odometry increment in the base frame;
        ``widen`` multiplies the noise ``along`` the travel or sideways (motion adaptation's wide parts,
        rgbd_mcl.mcl.motion.WIDENED_ROWS), ``stream`` keys its draws."""
        key = stream_key(self.config.seed, self.iteration, stream)
        call = prediction_call(self.states, T_u, self.config.motion, key, widen, along)
        self.executor.run(call, 0, self.states.shape[1])

    def correct(self, observation: Observation) -> None:
        """Weights from the likelihood of a random subset Z' of the observation (eq. 7-9)."""
        obs = observation
        if len(observation) > self.config.points:
            obs = drawn(lambda rng: observation.subset(self.config.points, rng), self.config.seed, self.iteration,
                        len(observation))
        if len(obs) == 0:
            return
        loglik = np.empty(self.states.shape[1])
        call = likelihood_call(self.index, self.config.sensor, self.T_base_camera, obs, self.states, loglik)
        self.executor.run(call, 0, self.states.shape[1])
        # "sum" weighting already is log(mean_j p_j); the product is a sum over points.
        self.point_log_likelihood = loglik / len(obs) if self.config.sensor.weighting == "product" else loglik
        tempered = loglik * (self.config.sensor.weight_scale(len(obs)) * self.annealing_factor())
        # weights since the last resampling multiply (nav2_amcl's resample_interval); after one they are uniform
        self.log_weights = tempered if self._resampled else self.log_weights + tempered
        self._resampled = False

    def annealing_factor(self) -> float:
        """This iteration's multiplier on the tempered log-likelihood: below 1 while a global spread is
        annealed (rgbd_mcl.mcl.annealing), else 1."""
        annealing, k = self.config.annealing, self.annealed
        if annealing is None or k is None:
            return 1.0
        return annealing.factor(k, self.config.sensor.effective_points)

    def weighted_particles(self) -> tuple[F64, F64]:
        """The set the last estimate was taken from: states (D, N) and normalised weights (N,), before
        resampling made the weights uniform. Valid until the next step (a predict-only step moves it)."""
        states, log_weights = self._weighted
        return states, normalised_weights(log_weights)

    def estimate(self) -> Estimate:
        return estimate(self.states, self.log_weights)

    def resample(self, estimate: Estimate | None = None, size: int | None = None) -> None:
        """The paper's sort / keep half / regenerate from the best quarter, or systematic resampling (its
        repeated copies jittered by a kernel of the estimate's spread, a regularised particle filter, never
        less than ``regeneration_sigma``); with ``adaptive``, into a set of the size KLD sampling asks for
        (rgbd_mcl.mcl.kld). ``estimate``: the one just taken from these weights (None: taken here), whose
        covariance sets that kernel. ``size``: the count to draw (default the set's own; KLD sampling's
        when adaptive), which motion adaptation's doubled set needs."""
        cfg = self.config
        if cfg.adaptive is not None:
            pool = paper_parents(self.log_weights)[0] if cfg.resampling == "paper" else None
            size = kld_particle_count(self.states, self.log_weights, cfg.adaptive, cfg.seed, self.iteration, pool)
        if cfg.resampling == "paper":
            new, first_new = paper_resampled(self.states, self.log_weights, size)
        else:
            new, first_new = systematic_resampled(self.states, self.log_weights, cfg.seed, self.iteration, size)
        key = stream_key(cfg.seed, self.iteration, _RESAMPLE)
        sigma = cfg.regeneration()
        if cfg.resampling == "systematic":
            spread = np.sqrt(np.diag((self.estimate() if estimate is None else estimate).covariance))
            sigma = np.maximum(sigma, kernel_bandwidth(new.shape[1], cfg.dim) * spread)
        if first_new < new.shape[1]:
            self.executor.run(jitter_call(new, sigma, key), first_new, new.shape[1])
        self.states = new
        self._reset_weights()

    def step(self, T_u: F64, observation: Observation | None, resample: bool = True) -> Estimate:
        """One iteration: predict, correct (skipped without an observation), estimate, resample (unless
        ``resample`` is false: the weights then carry over and multiply with the next correction's). With
        motion adaptation, a resampling frame the camera disagrees with is predicted and corrected once
        more with wider noise, and both sets go to the estimate and the resampling
        (rgbd_mcl.mcl.adaptation); both passes count in predict and correct."""
        t0 = time.perf_counter()
        self.point_log_likelihood = None
        observed = observation if observation is not None and len(observation) > 0 else None
        adaptation = self.adaptation if observed is not None and resample else None
        # the set before its prediction, which a disagreeing frame predicts again (11 kB at 200 particles)
        before = (self.states.copy(), self.log_weights, self._resampled) if adaptation is not None else None
        self.predict(T_u)
        t1 = time.perf_counter()
        if observed is not None:
            self.correct(observed)
        t2 = time.perf_counter()
        size = None
        self.widened = False
        if adaptation is not None and before is not None and observed is not None:
            size = self.states.shape[1]
            dt_predict, dt_correct = self._adapt(adaptation, before, T_u, observed)
            t1 += dt_predict
            t2 += dt_predict + dt_correct
        if observed is not None and self.annealed is not None:  # one count for both passes of an adapted frame
            self.annealed += 1
            if self.annealing_factor() >= 1.0:
                self.annealed = None
        result = self.estimate()
        self.ess = effective_sample_size(self.log_weights)
        self._weighted = (self.states, self.log_weights)  # resampling makes new arrays: these stay as they are
        t3 = time.perf_counter()
        if resample and observed is not None:
            self.resample(result, size)
        if self.after_step is not None:
            self.after_step(self, result)
        t4 = time.perf_counter()
        self.timings_ms = {"predict": (t1 - t0) * 1e3, "correct": (t2 - t1) * 1e3, "estimate": (t3 - t2) * 1e3,
                           "resample": (t4 - t3) * 1e3}
        self.iteration += 1
        return result

    def _adapt(self, adaptation: AdaptationState, before: tuple[F64, F64, bool], T_u: F64,
               observation: Observation) -> tuple[float, float]:
        """A frame the camera disagrees with: the same particles predicted again with wider noise along
        the travel and corrected on the same points, appended to the ordinary set (the wide mixture); if
        the frame still disagrees, once more with wider noise sideways, a part kept only where its best
        particles fit better than the rest's (along a blank wall it gains nothing, and would only spread
        the set along the wall). Returns the seconds the wide parts spent predicting and correcting."""
        top = math.ceil(adaptation.config.top_fraction * self.states.shape[1])
        outlier = self.config.sensor.outlier
        assert self.point_log_likelihood is not None
        fit = point_likelihood(self.point_log_likelihood, top, outlier)
        if not adaptation.disagrees(fit):
            adaptation.settle(fit, disagreed=False)
            return 0.0, 0.0
        inflation = adaptation.config.inflation
        travel, dt_predict, dt_correct = self._wide_part(before, T_u, observation, inflation, "travel", _WIDER)
        parts = [(self.states, self.log_weights, self.point_log_likelihood), travel]
        fit = point_likelihood(np.concatenate([p[2] for p in parts]), top, outlier)
        if adaptation.config.sideways and adaptation.disagrees(fit):
            sideways, dt_p, dt_c = self._wide_part(before, T_u, observation, inflation, "sideways", _SIDEWAYS)
            dt_predict, dt_correct = dt_predict + dt_p, dt_correct + dt_c
            if point_likelihood(sideways[2], top, outlier) > fit:
                parts.append(sideways)
                adaptation.sideways += 1
        self.states = np.ascontiguousarray(np.hstack([p[0] for p in parts]))
        self.log_weights = np.concatenate([p[1] for p in parts])
        self.point_log_likelihood = np.concatenate([p[2] for p in parts])
        adaptation.widened += 1
        self.widened = True
        if len(parts) > 2:  # the sideways part joined: the frame's fit is now the three parts'
            fit = point_likelihood(self.point_log_likelihood, top, outlier)
        adaptation.settle(fit, disagreed=True)
        return dt_predict, dt_correct

    def _wide_part(self, before: tuple[F64, F64, bool], T_u: F64, observation: Observation, widen: float,
                   along: str, stream: int) -> tuple[tuple[F64, F64, F64], float, float]:
        """The set ``before`` this frame's prediction, predicted with ``widen`` times the noise ``along``
        the travel or sideways and corrected on the frame's points: its states, log-weights and per-point
        log-likelihoods, and the seconds predicting and correcting took. The filter's own set is left as
        it was."""
        kept = self.states, self.log_weights, self.point_log_likelihood, self._resampled
        self.states, self.log_weights, self._resampled = before[0].copy(), before[1], before[2]
        t0 = time.perf_counter()
        self.predict(T_u, widen, along, stream)
        t1 = time.perf_counter()
        self.correct(observation)
        t2 = time.perf_counter()
        assert self.point_log_likelihood is not None
        part = self.states, self.log_weights, self.point_log_likelihood
        self.states, self.log_weights, self.point_log_likelihood, self._resampled = kept
        return part, t1 - t0, t2 - t1
