"""Real-time mode: choose |Z'| (points per iteration) so that each iteration meets a deadline 1/rate.

The correction dominates an iteration and costs about the same per particle-point pair, so the controller
keeps one figure, the iteration time per pair (ns), smoothed over iterations, and picks the most points
whose predicted time fits ``headroom`` of the deadline. Folding the fixed per-iteration cost (prediction,
resampling, Python) into that figure over-predicts at few points, but at the operating point the estimate
is exact (predicted = measured), so the loop settles where the measured time meets the target; it moves
there geometrically, by a factor fixed cost / target per step.

Only the point count is adapted. Fewer particles would also cut the time, but in tracking the particle
set's spread is what absorbs odometry error, and the filter's state arrays are sized once per run.

``run_realtime`` drives a localizer over steps with a controller and returns its accuracy and deadline
misses; ``realtime_study`` compares rates with the unconstrained run. No I/O here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.filter import PHASES, MonteCarloLocalizer
from rgbd_mcl.runner import Record, Step, accuracy_summary, run


class DeadlineController:
    """Points per iteration for a target rate, from a smoothed cost per particle-point pair.

    ``headroom`` is the share of the deadline aimed at (iteration times scatter; the rest absorbs it).
    The estimate follows a slower iteration with weight ``rise`` and a faster one with weight ``fall``:
    quick to back off after a miss, slow to trust one lucky iteration. The first ``settle`` iterations
    take the measured cost as it is, so the controller reaches its operating point in a few iterations
    instead of creeping up from the first one, whose cost per pair the fixed cost inflates.
    """

    def __init__(
        self, rate_hz: float, min_points: int = 50, max_points: int = 500, *, headroom: float = 0.8,
        rise: float = 0.5, fall: float = 0.15, settle: int = 5, initial_points: int | None = None,
    ) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ConfigError(f"rate: expected a positive rate in Hz, got {rate_hz}")
        if not 1 <= min_points <= max_points:
            raise ConfigError(f"points: expected 1 <= min_points <= max_points, got {min_points}, {max_points}")
        if not 0.0 < headroom <= 1.0:
            raise ConfigError(f"headroom: expected a share of the deadline in (0, 1], got {headroom}")
        if not (0.0 < rise <= 1.0 and 0.0 < fall <= 1.0):
            raise ConfigError(f"smoothing: expected weights in (0, 1], got rise={rise}, fall={fall}")
        if settle < 0:
            raise ConfigError(f"settle: expected a number of iterations >= 0, got {settle}")
        self.rate_hz = float(rate_hz)
        self.min_points, self.max_points = int(min_points), int(max_points)
        self.headroom, self.rise, self.fall, self.settle = headroom, rise, fall, settle
        # Start low: the first iteration measures the cost before the controller spends the budget.
        start = min_points if initial_points is None else initial_points
        self.initial_points = int(np.clip(start, min_points, max_points))
        self.ns_per_pair: float | None = None
        self.iterations = 0
        self.misses = 0

    @property
    def deadline_ms(self) -> float:
        return 1000.0 / self.rate_hz

    @property
    def miss_rate(self) -> float:
        return self.misses / self.iterations if self.iterations else 0.0

    def next_points(self, particles: int) -> int:
        """|Z'| for the next iteration with ``particles`` particles, within [min_points, max_points]."""
        if self.ns_per_pair is None:
            return self.initial_points
        budget_ns = self.headroom * self.deadline_ms * 1e6
        n = math.floor(budget_ns / (self.ns_per_pair * max(particles, 1)))
        return int(min(max(n, self.min_points), self.max_points))

    def update(self, iteration_ms: float, points: int, particles: int) -> bool:
        """Account for an iteration that took ``iteration_ms`` with ``points`` x ``particles`` pairs;
        returns whether it missed the deadline."""
        missed = iteration_ms > self.deadline_ms
        self.iterations += 1
        self.misses += int(missed)
        if points > 0 and particles > 0 and iteration_ms > 0:
            sample = iteration_ms * 1e6 / (points * particles)
            if self.ns_per_pair is None or self.iterations <= self.settle:
                self.ns_per_pair = sample
            else:
                weight = self.rise if sample > self.ns_per_pair else self.fall
                self.ns_per_pair += weight * (sample - self.ns_per_pair)
        return missed


@dataclass(frozen=True)
class RealtimeResult:
    """One run over the steps: per-iteration ``records``, the points used, and JSON-able ``summary``."""

    records: list[Record]
    points: list[int]
    iteration_ms: list[float]
    summary: dict[str, Any]


def _iteration_ms(record: Record) -> float:
    return float(sum(record.timings_ms[p] for p in PHASES))


def run_realtime(
    localizer: MonteCarloLocalizer, steps: Sequence[Step], controller: DeadlineController | None = None,
    on_record: Callable[[Record], Any] | None = None,
) -> RealtimeResult:
    """Run the localizer over ``steps``, with ``controller`` choosing |Z'| before every iteration (None:
    the configured points throughout). The iteration time is the filter's own (predict + correct +
    estimate + resample); misses are counted against ``controller``'s deadline when there is one."""
    particles = localizer.config.particles
    used: list[int] = []
    times: list[float] = []

    def choose() -> None:
        if controller is not None:
            n = controller.next_points(particles)
            if n != localizer.config.points:
                localizer.config = replace(localizer.config, points=n)

    def hook(record: Record, _step: Step) -> None:
        ms = _iteration_ms(record)
        used.append(record.points)
        times.append(ms)
        if controller is not None:
            controller.update(ms, record.points, particles)
        choose()  # for the next iteration, outside its timing
        if on_record is not None:
            on_record(record)

    choose()
    records = run(localizer, steps, hook)
    summary: dict[str, Any] = {**accuracy_summary(records), **_timing(times, used)}
    if controller is not None:
        summary.update(rate_hz=controller.rate_hz, deadline_ms=controller.deadline_ms,
                       misses=controller.misses, miss_rate=controller.miss_rate,
                       ns_per_pair=controller.ns_per_pair)
    return RealtimeResult(records, used, times, summary)


def _timing(times: list[float], points: list[int]) -> dict[str, Any]:
    if not times:
        return {}
    t, p = np.asarray(times), np.asarray(points)
    return {"iterations": len(t), "iteration_ms_mean": float(t.mean()), "iteration_ms_median": float(np.median(t)),
            "iteration_ms_p95": float(np.percentile(t, 95)), "iteration_ms_max": float(t.max()),
            "points_mean": float(p.mean()), "points_median": float(np.median(p)), "points_min": int(p.min()),
            "points_max": int(p.max())}


def _combine(mode: str, runs: list[RealtimeResult], seeds: Sequence[int], rates: Sequence[float]) -> dict[str, Any]:
    """One summary over the runs of one mode (one per filter seed): ATE mean and spread, pooled times."""
    ates = [r.summary["ate_rmse_m"] for r in runs if "ate_rmse_m" in r.summary]
    times = [t for r in runs for t in r.iteration_ms]
    s: dict[str, Any] = {"mode": mode, "seeds": list(seeds), **_timing(times, [p for r in runs for p in r.points])}
    if ates:
        s.update(ate_rmse_m=float(np.mean(ates)), ate_rmse_std_m=float(np.std(ates)), ate_rmse_runs_m=ates,
                 ate_max_m=max(r.summary["ate_max_m"] for r in runs))
    first = runs[0].summary
    if "rate_hz" in first:
        misses = sum(r.summary["misses"] for r in runs)
        s.update(rate_hz=first["rate_hz"], deadline_ms=first["deadline_ms"], misses=misses,
                 miss_rate=misses / max(len(times), 1),
                 ns_per_pair=float(np.mean([r.summary["ns_per_pair"] for r in runs])))
    else:  # what this fixed point count would have missed at each rate
        t = np.asarray(times)
        s["misses_at"] = {f"{r:g}": int((t > 1000.0 / r).sum()) for r in rates}
    return s


def realtime_study(
    make_localizer: Callable[[int], MonteCarloLocalizer], steps: Sequence[Step], rates: Sequence[float],
    min_points: int = 50, max_points: int = 500, seeds: Sequence[int] = (0,),
    on_result: Callable[[dict[str, Any]], Any] | None = None,
    on_iteration: Callable[[Record], Any] | None = None, **controller_options: Any,
) -> list[dict[str, Any]]:
    """The accuracy cost of real time: unconstrained runs at ``max_points``, runs at each rate with a
    DeadlineController, and runs at a fixed ``min_points`` (the floor the controller can fall to).

    Each mode runs once per filter seed in ``seeds``: one run's ATE moves with its random draws by more
    than a change of points does, so compare means against their spread (``ate_rmse_std_m``).
    ``make_localizer(seed)`` returns a fresh localizer initialised at the start, with that filter seed;
    ``on_result`` sees each mode's summary, ``on_iteration`` every iteration's record. Summaries carry
    ``mode``, ``ate_rmse_m`` (mean over seeds), ``ate_vs_unconstrained``, timing and point figures, and
    ``misses`` (rates) or ``misses_at`` (fixed modes: what each rate would have counted).
    """
    modes: list[tuple[str, int | None, float | None]] = [("unconstrained", max_points, None)]
    modes += [(f"{rate:g} Hz", None, rate) for rate in rates]
    modes.append((f"fixed {min_points} points", min_points, None))
    results: list[dict[str, Any]] = []
    for mode, points, rate in modes:
        runs = []
        for seed in seeds:
            loc = make_localizer(seed)
            if points is not None:
                loc.config = replace(loc.config, points=points)
            controller = None if rate is None else DeadlineController(rate, min_points, max_points,
                                                                       **controller_options)
            runs.append(run_realtime(loc, steps, controller, on_iteration))
        s = _combine(mode, runs, seeds, rates)
        ref = results[0].get("ate_rmse_m") if results else None
        if ref and "ate_rmse_m" in s:
            s["ate_vs_unconstrained"] = s["ate_rmse_m"] / ref
        results.append(s)
        if on_result is not None:
            on_result(s)
    return results
