"""The real-time study: the accuracy cost of meeting a deadline 1/rate per iteration.

``run_realtime`` drives a Localizer (with its rgbd_mcl.mcl.deadline.DeadlineController) over steps and
returns its accuracy and deadline misses; ``realtime_study`` compares rates with the unconstrained run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rgbd_mcl.datasets.base import Step
from rgbd_mcl.evaluation import timing_stats
from rgbd_mcl.mcl.deadline import DeadlineController
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.pipeline.run import Record, accuracy_summary, run

#: ``make_localizer(seed, points, deadline)``: a fresh Localizer initialised at the route's start.
MakeLocalizer = Callable[[int, int, DeadlineController | None], Localizer]


@dataclass(frozen=True)
class RealtimeResult:
    """One run over the steps: per-iteration ``records``, the points used, and JSON-able ``summary``."""

    records: list[Record]
    points: list[int]
    iteration_ms: list[float]
    summary: dict[str, Any]


def run_realtime(
    localizer: Localizer, steps: Sequence[Step], on_record: Callable[[Record], Any] | None = None
) -> RealtimeResult:
    """Run ``localizer`` over ``steps``; its DeadlineController, if it has one, chooses |Z'| before every
    iteration. The iteration time is the filter's own (predict + correct + estimate + resample)."""
    used: list[int] = []
    times: list[float] = []

    def hook(record: Record, _step: Step) -> None:
        used.append(record.points)
        times.append(record.iteration_ms)
        if on_record is not None:
            on_record(record)

    records = run(localizer, steps, hook)
    summary: dict[str, Any] = {**accuracy_summary(records), **_timing(times, used)}
    controller = localizer.deadline
    if controller is not None:
        summary.update(rate_hz=controller.rate_hz, deadline_ms=controller.deadline_ms,
                       misses=controller.misses, miss_rate=controller.miss_rate,
                       ns_per_pair=controller.ns_per_pair)
    return RealtimeResult(records, used, times, summary)


def _timing(times: list[float], points: list[int]) -> dict[str, Any]:
    if not times:
        return {}
    t, p = timing_stats(times), np.asarray(points)
    return {"iterations": t.n, "iteration_ms_mean": t.mean, "iteration_ms_median": t.median,
            "iteration_ms_p95": t.p95, "iteration_ms_max": t.max,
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
    make_localizer: MakeLocalizer, steps: Sequence[Step], rates: Sequence[float],
    min_points: int = 50, max_points: int = 500, seeds: Sequence[int] = (0,),
    on_result: Callable[[dict[str, Any]], Any] | None = None,
    on_iteration: Callable[[Record], Any] | None = None, **controller_options: Any,
) -> list[dict[str, Any]]:
    """The accuracy cost of real time: unconstrained runs at ``max_points``, runs at each rate with a
    DeadlineController, and runs at a fixed ``min_points`` (the floor the controller can fall to).

    Each mode runs once per filter seed in ``seeds``: one run's ATE moves with its random draws by more
    than a change of points does, so compare means against their spread (``ate_rmse_std_m``).
    ``make_localizer(seed, points, deadline)`` returns a fresh Localizer initialised at the start, with
    that filter seed, ``points`` per iteration and the DeadlineController (or None);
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
            controller = None if rate is None else DeadlineController(rate, min_points, max_points,
                                                                       **controller_options)
            loc = make_localizer(seed, max_points if points is None else points, controller)
            runs.append(run_realtime(loc, steps, on_iteration))
        s = _combine(mode, runs, seeds, rates)
        ref = results[0].get("ate_rmse_m") if results else None
        if ref and "ate_rmse_m" in s:
            s["ate_vs_unconstrained"] = s["ate_rmse_m"] / ref
        results.append(s)
        if on_result is not None:
            on_result(s)
    return results
