"""Failure recovery: augmented MCL (Thrun, Burgard and Fox, Probabilistic Robotics, table 8.3).

A tracking filter whose particles no longer explain what the camera sees (the robot was carried away,
odometry failed, the filter diverged) cannot come back by itself: every particle sits in the wrong place.
Augmented MCL watches the likelihood the particles reach: a short-term average ``w_fast`` and a
long-term average ``w_slow`` (alpha_fast > alpha_slow). While things go well the two agree; when the
likelihood collapses ``w_fast`` falls first, and a share ``max_fraction * max(0, 1 - w_fast / w_slow)`` of
the particles is replaced by poses drawn uniformly over the free floor. A severe collapse (or a partial
one that injections do not mend) re-initialises the whole set, optionally with more particles than
tracking needs. Until the fit is back for ``confirm`` corrections the set keeps drawing some particles
globally and regenerates with wider noise; then it shrinks back to the tracking count.

Where this differs from the book, it is for robust detection:

* the statistic is the likelihood per observed point (the geometric mean over Z' of p(z | s)) above the
  outlier floor, not the product over the points, so it depends neither on |Z'| nor on the floor and
  lies in [0, 1];
* it is averaged over the best particles (a quarter of the tracking count), not all of them: injected
  particles score badly by design, and counting them would lower ``w_fast`` and call for more injections;
* while the fit is poor ``w_slow`` learns ten times slower, so a wrong place that fits in part does not
  become the new normal.

Every draw is keyed by (seed, iteration), on the calling thread, so a run does not depend on the executor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Literal, NamedTuple

import numpy as np

from rgbd_mcl._limits import max_particles
from rgbd_mcl._types import F64
from rgbd_mcl._validate import check_field_types, check_range
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.free_space import FreeSpace
from rgbd_mcl.mcl._random import generator
from rgbd_mcl.mcl.estimation import Estimate, point_likelihood
from rgbd_mcl.mcl.filter import FilterConfig, ParticleFilter, check_regeneration_sigma
from rgbd_mcl.mcl.state import level_states, quaternion_product

_INJECT, _REINIT = 0x1E, 0x2E


@dataclass(frozen=True)
class RecoveryConfig:
    """When to inject and how many. Ratios are w_fast / w_slow; on the 20 m demo route it stays above
    0.8 while tracking and falls below 0.15 within a few frames of a kidnapping."""

    alpha_slow: float = 0.01
    alpha_fast: float = 0.5
    #: Inject global particles below this ratio ...
    threshold: float = 0.6
    #: ... and re-initialise the whole set below this one.
    severe: float = 0.35
    #: At most this share of the set is replaced in one injection (the rest keeps what the filter knows).
    max_fraction: float = 0.25
    #: The statistic averages the per-point likelihood over the best particles, this share of the
    #: filter's tracking count.
    top_fraction: float = 0.25
    #: Corrections before any decision: w_slow is a running mean until then.
    warmup: int = 10
    #: Iterations after a re-initialisation before the next injection or re-initialisation.
    cooldown: int = 10
    #: Corrections in a row below ``threshold`` after which injections give way to a re-initialisation
    #: (the set has settled on a place that fits only partly).
    patience: int = 5
    #: A re-initialisation counts as done once the ratio has been above this for ``confirm`` corrections
    #: in a row (and the estimate's cluster holds ``converged_cluster_weight``) ...
    healthy: float = 0.75
    confirm: int = 10
    #: ... and until then this share of the set is drawn globally again at every iteration, so a set
    #: that settled early on a look-alike place keeps a chance to find the right one.
    explore_fraction: float = 0.1
    #: Regeneration noise (metres, metres, radians) while recovering: wider than tracking's, so the copies
    #: of a rough first fit explore its basin instead of sharpening it where it is (None: unchanged).
    regeneration_sigma: tuple[float, ...] | None = (0.04, 0.04, 0.02)
    #: Particles of a re-initialisation (None: the filter's own count); shrunk back once converged.
    global_particles: int | None = None
    #: The set counts as converged again when the estimate's cluster holds this share of the weight.
    converged_cluster_weight: float = 0.5

    def __post_init__(self) -> None:
        check_field_types(self, "recovery")
        for name in ("warmup", "cooldown", "patience", "confirm"):
            check_range(f"recovery.{name}", getattr(self, name), 0, 1_000_000)
        if self.regeneration_sigma is not None:
            check_regeneration_sigma("recovery.regeneration_sigma", self.regeneration_sigma)
        if self.global_particles is not None:
            if isinstance(self.global_particles, bool) or not isinstance(self.global_particles, int):
                raise ConfigError(f"recovery.global_particles: expected a whole number or None, got "
                                  f"{self.global_particles!r}")
            check_range("recovery.global_particles", self.global_particles, 4, max_particles())
        if not 0.0 < self.alpha_slow < self.alpha_fast <= 1.0:
            raise ConfigError(
                f"recovery: expected 0 < alpha_slow < alpha_fast <= 1, got alpha_slow="
                f"{self.alpha_slow}, alpha_fast={self.alpha_fast}"
            )
        if not 0.0 <= self.severe <= self.threshold <= self.healthy <= 1.0:
            raise ConfigError(
                f"recovery: expected 0 <= severe <= threshold <= healthy <= 1, got severe="
                f"{self.severe}, threshold={self.threshold}, healthy={self.healthy}"
            )
        if not all(0.0 < f <= 1.0 for f in (self.max_fraction, self.top_fraction, self.explore_fraction)):
            raise ConfigError("recovery: expected max_fraction, top_fraction and explore_fraction in (0, 1]")


class RecoveryEvent(NamedTuple):
    """What the recovery did at one iteration: ``kind`` "inject" (after a partial collapse), "reinit" or
    "shrink"; ``particles`` drawn, spread or (for "shrink") left; ``ratio`` w_fast / w_slow then."""

    iteration: int
    kind: Literal["inject", "reinit", "shrink"]
    ratio: float
    particles: int


@dataclass
class AugmentedRecovery:
    """The step hook (ParticleFilter.after_step) of augmented MCL over ``free_space``.

    >>> mcl.after_step = AugmentedRecovery(FreeSpace.from_map(point_map))  # doctest: +SKIP
    """

    free_space: FreeSpace
    config: RecoveryConfig = field(default_factory=RecoveryConfig)
    w_slow: float = math.nan
    w_fast: float = math.nan
    corrections: int = 0
    low_streak: int = 0
    good_streak: int = 0
    #: Between a re-initialisation and its confirmation.
    recovering: bool = False
    #: Injections, re-initialisations and shrinks (exploration draws are only counted: they are many).
    events: list[RecoveryEvent] = field(default_factory=list)
    explored_particles: int = 0
    _quiet_until: int = -1
    _tracking: FilterConfig | None = None

    @property
    def reinitialisations(self) -> int:
        return sum(e.kind == "reinit" for e in self.events)

    @property
    def injections(self) -> int:
        return sum(e.kind == "inject" for e in self.events)

    @property
    def injected_particles(self) -> int:
        return sum(e.particles for e in self.events if e.kind == "inject")

    @property
    def ratio(self) -> float:
        return self.w_fast / self.w_slow if self.w_slow > 0 else math.nan

    def __call__(self, mcl: ParticleFilter, estimate: Estimate) -> None:
        if mcl.point_log_likelihood is None:
            return  # a predict-only step says nothing about the fit
        cfg = self.config
        # A share of the tracking count, not of the set: an enlarged set's true mode starts small.
        w = point_likelihood(mcl.point_log_likelihood, math.ceil(cfg.top_fraction * mcl.config.particles),
                             mcl.config.sensor.outlier)
        self.corrections += 1
        if self.corrections == 1:
            self.w_slow = self.w_fast = w
        # Running means until 1/k drops below alpha, so the first frames do not set w_slow alone.
        alpha_slow = cfg.alpha_slow if not self.ratio < cfg.threshold else 0.1 * cfg.alpha_slow
        self.w_slow += max(alpha_slow, 1.0 / self.corrections) * (w - self.w_slow)
        self.w_fast += max(cfg.alpha_fast, 1.0 / self.corrections) * (w - self.w_fast)
        if self.corrections <= cfg.warmup:
            return
        ratio, n = self.ratio, mcl.states.shape[1]
        quiet = mcl.iteration < self._quiet_until
        # Counted after a cooldown only: a new set needs the cooldown to show what it found.
        self.low_streak = self.low_streak + 1 if ratio < cfg.threshold and not quiet else 0
        if self.recovering:
            good = ratio >= cfg.healthy and estimate.cluster_weight >= cfg.converged_cluster_weight
            self.good_streak = self.good_streak + 1 if good else 0
            if self.good_streak >= cfg.confirm:
                # Found again: halve an enlarged set at each iteration, best particles first.
                if n > mcl.config.particles:
                    self._shrink(mcl, max(mcl.config.particles, n // 2), ratio)
                if mcl.states.shape[1] <= mcl.config.particles:
                    self._end_recovery(mcl)
                return
        if not quiet:
            if ratio < cfg.severe or self.low_streak > cfg.patience:
                self._reinit(mcl, estimate, ratio)
                return
            if ratio < cfg.threshold:
                k = max(1, round((1.0 - ratio) * cfg.max_fraction * n))
                self._inject(mcl, estimate, k, ratio, "inject")
                return
        if self.recovering:
            self._inject(mcl, estimate, max(1, round(cfg.explore_fraction * n)), ratio, "explore")

    # -- the three actions -------------------------------------------------------------------------
    def _inject(
        self,
        mcl: ParticleFilter,
        estimate: Estimate,
        k: int,
        ratio: float,
        kind: Literal["inject", "explore"],
    ) -> None:
        n = mcl.states.shape[1]
        rng = generator(mcl.config.seed, mcl.iteration, _INJECT)
        if mcl.config.resampling == "paper":
            indices = np.arange(n - k, n)  # the regenerated copies; the best half stays as it is
        else:
            indices = np.sort(rng.choice(n, size=k, replace=False))
        mcl.inject(self._global_states(mcl, estimate, k, rng), indices)
        if kind == "inject":
            self.events.append(RecoveryEvent(mcl.iteration, kind, ratio, k))
        else:
            self.explored_particles += k

    def _reinit(self, mcl: ParticleFilter, estimate: Estimate, ratio: float) -> None:
        n = self.config.global_particles or mcl.config.particles
        rng = generator(mcl.config.seed, mcl.iteration, _REINIT)
        mcl.set_particles(self._global_states(mcl, estimate, n, rng))
        mcl.anneal()
        self._quiet_until = mcl.iteration + self.config.cooldown
        self.low_streak = self.good_streak = 0
        if not self.recovering and self.config.regeneration_sigma is not None:
            self._tracking = mcl.config
            mcl.config = replace(mcl.config, regeneration_sigma=self.config.regeneration_sigma)
        self.recovering = True
        self.events.append(RecoveryEvent(mcl.iteration, "reinit", ratio, n))

    def _end_recovery(self, mcl: ParticleFilter) -> None:
        self.recovering = False
        if self._tracking is not None:
            mcl.config, self._tracking = self._tracking, None

    def _shrink(self, mcl: ParticleFilter, n: int, ratio: float) -> None:
        states = mcl.states
        if mcl.config.resampling == "paper":
            keep = np.arange(n)  # the paper's scheme puts the best half first, in rank order
        else:
            keep = np.linspace(0, states.shape[1] - 1, n).round().astype(np.int64)  # a systematic subsample
        mcl.set_particles(states[:, keep])
        self.events.append(RecoveryEvent(mcl.iteration, "shrink", ratio, n))

    def _global_states(
        self, mcl: ParticleFilter, estimate: Estimate, k: int, rng: np.random.Generator
    ) -> F64:
        """k states uniform over the free floor and yaw; a 6-DOF state keeps the height and the tilt of
        the estimate (a wheeled robot's camera height and tilt do not change when it is carried): its
        rotation turned about the map's z by a uniform angle."""
        xy = self.free_space.sample(k, rng)
        yaw = rng.uniform(-np.pi, np.pi, k)
        if mcl.config.dim == 3:
            return np.ascontiguousarray(np.vstack([xy.T, yaw]))
        state = np.asarray(estimate.state, np.float64)
        turns = level_states(xy, yaw, state[2])
        turns[3:] = quaternion_product(turns[3:], state[3:, None])
        return turns

    def summary(self, before: int | None = None) -> dict[str, int | float | None]:
        """Counts for a run's summary; with ``before``, ``false_alarms`` counts injections and
        re-initialisations at iterations before it (a kidnapping's, say)."""
        out: dict[str, int | float | None] = {
            "reinitialisations": self.reinitialisations,
            "injections": self.injections,
            "injected_particles": self.injected_particles,
            "explored_particles": self.explored_particles,
            "likelihood_ratio_final": None if math.isnan(self.ratio) else self.ratio,
        }
        if before is not None:
            out["false_alarms"] = sum(e.kind != "shrink" and e.iteration < before for e in self.events)
        return out


#: The robot counts as found (after a kidnapping or a global start) once its error stays below
#: RECOVERED_ERROR_M for RECOVERED_HOLD iterations in a row.
RECOVERED_ERROR_M = 0.2
RECOVERED_HOLD = 10


def recovered_after(
    errors_m: Sequence[float] | F64, start: int, threshold_m: float = RECOVERED_ERROR_M, hold: int = RECOVERED_HOLD
) -> int | None:
    """Iterations from ``start`` until the error drops below ``threshold_m`` and stays there for ``hold``
    iterations (None if it never does)."""
    below = np.asarray(errors_m, np.float64)[start:] < threshold_m  # NaN counts as not below
    for i in range(below.size - hold + 1):
        if below[i : i + hold].all():
            return i
    return None
