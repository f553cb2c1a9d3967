"""The paper's thread-scaling study (sec. V, Fig. 8): response time per iteration against threads.

Every (strategy, threads, particles) cell runs the same fixed workload: the same steps, the same seed,
the same number of iterations after a warm-up, so its figures compare with each other in one run. The
baseline is the same filter written as a Python user would without this package (scipy's cKDTree,
whose ``workers`` argument gives it the same thread count, and numpy).

A cell's record (JSON-able): ``strategy``, ``threads``, ``particles``, ``points``, ``index``,
``iterations``; ``mean_ms``, ``median_ms``, ``p95_ms`` per iteration; ``speedup`` (median at T = 1 of the
same strategy over this median) and ``vs_baseline`` (the scipy baseline's median at the same T over this
one; > 1 is faster); ``phase_median_ms`` {predict, correct, resample}. Where the time goes, as medians
per iteration: ``kernel_ms`` inside ``executor.run``, ``overhead_ms`` outside it (Python between the
kernels), ``dispatch_ms`` inside it but outside the busiest thread's kernel time (thread start, wake-up, join
and waiting for a core; None
for prange, whose ranges run inside numba); ``correct_ns_per_pair`` (wall time of the correction kernel
per particle-point pair) and ``correct_cpu_ns_per_pair`` (summed over the threads). Hygiene:
``threads_started`` and ``threads_started_per_s`` (create-join makes T per phase), ``thread_ids`` (distinct
OS threads that ran a range), ``py_threads_leaked``, ``os_threads_before`` / ``os_threads_after``,
``ctx_switches_per_iter``, ``loadavg_1m`` when the cell started and ``others_cpu_share``, the share of
the machine's CPUs other processes used meanwhile (a busy core caps any thread speed-up). With ``rate_hz`` a DeadlineController
picks the points per iteration and the record adds ``rate_hz``, ``deadline_misses``, ``miss_rate``,
``points_mean``.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any, NamedTuple, Self

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.index import NeighbourIndex
from rgbd_mcl.mcl.deadline import DeadlineController
from rgbd_mcl.mcl.executor import Executor, KernelCall
from rgbd_mcl.mcl.filter import PHASES, FilterConfig
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.mcl.observation import Observation
from rgbd_mcl.parallel import STRATEGY_NAMES, make_executor
from rgbd_mcl.pipeline.run import feed
from rgbd_mcl.studies.baseline import BASELINE, run_baseline
from rgbd_mcl.studies.system import (
    cpu_seconds,
    ctx_switches,
    os_thread_count,
    others_cpu_share,
    settled_os_threads,
)
from rgbd_mcl.studies.workload import time_stats

#: The paper's largest thread count (Fig. 8).
MAX_THREADS = 16


def _median(values: F64) -> float | None:
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else None


class _Probe:
    """An executor that times the one it wraps: each ``run`` and, where ranges run as Python calls (not
    prange), each range on its own thread. Two clock reads per range: cheap beside a kernel."""

    def __init__(self, inner: Executor) -> None:
        self.inner, self.name, self.threads = inner, inner.name, inner.threads
        self._per_range = inner.name != "prange"
        self.calls = 0
        self.thread_ids: set[int] = set()
        self.clear()

    def clear(self) -> None:
        """Zero the per-iteration sums."""
        self.run_s = self.critical_s = self.correct_s = self.correct_cpu_s = 0.0

    def run(self, call: KernelCall, start: int, end: int) -> None:
        busy: dict[int, float] = {}  # thread -> seconds in kernels (a pool thread may run several ranges)
        inner_call = call
        if self._per_range:
            kernel = call.kernel

            def timed(*args: Any) -> None:
                t = time.perf_counter()
                kernel(*args)
                ident = threading.get_native_id()
                busy[ident] = busy.get(ident, 0.0) + time.perf_counter() - t

            inner_call = call._replace(kernel=timed)
        t0 = time.perf_counter()
        self.inner.run(inner_call, start, end)
        dt = time.perf_counter() - t0
        self.calls += 1
        self.thread_ids.update(busy)
        self.run_s += dt
        self.critical_s += max(busy.values()) if busy else math.nan
        if call.phase == "correct":
            self.correct_s += dt
            self.correct_cpu_s += sum(busy.values()) if busy else math.nan

    def close(self) -> None:
        pass  # the caller closes the executor it made

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def run_cell(
    index: NeighbourIndex, T_base_camera: F64, steps: Sequence[Step], start_pose: F64, config: FilterConfig,
    strategy: str, threads: int, iterations: int, warmup: int = 20, rate_hz: float | None = None,
    min_points: int = 50,
) -> dict[str, Any]:
    """Time ``iterations`` filter iterations (after ``warmup``) with one strategy and thread count; with
    ``rate_hz``, a DeadlineController picks |Z'| in [min_points, config.points] every iteration (it
    learns during the warm-up too). See the module docstring for the record."""
    if iterations < 1:
        raise ConfigError(f"iterations: expected at least 1, got {iterations}")
    n = config.particles
    cols = ("total", "run", "critical", "correct", "correct_cpu", "points")
    m = {c: np.full(iterations, np.nan) for c in cols}
    phases = {p: np.empty(iterations) for p in PHASES}
    controller = None if rate_hz is None else DeadlineController(rate_hz, min(min_points, config.points), config.points)
    misses_before = 0
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    py_before, os_before = threading.active_count(), os_thread_count()
    ctx0, cpu0, t_start = ctx_switches(), cpu_seconds(), time.perf_counter()
    executor = make_executor(strategy, threads)
    try:
        probe = _Probe(executor)
        localizer = Localizer(index.point_map, None, T_base_camera, config, index=index, executor=probe,
                              deadline=controller)
        for i in range(-warmup, iterations):
            if i == 0:
                probe.calls, probe.thread_ids = 0, set()
                misses_before = 0 if controller is None else controller.misses
                ctx0, cpu0, t_start = ctx_switches(), cpu_seconds(), time.perf_counter()
            step = steps[i % len(steps)]
            if i % len(steps) == 0:  # the end of the route: start again
                localizer.initialize(start_pose)
            probe.clear()
            t0 = time.perf_counter()
            pose = feed(localizer, step)
            dt = (time.perf_counter() - t0) * 1e3
            if i < 0:
                continue
            for c, v in zip(cols, (dt, probe.run_s * 1e3, probe.critical_s * 1e3, probe.correct_s * 1e3,
                                   probe.correct_cpu_s * 1e3, pose.points)):
                m[c][i] = v
            for p in PHASES:
                phases[p][i] = pose.timings_ms[p]
        wall_s = time.perf_counter() - t_start
        ctx1, cpu1 = ctx_switches(), cpu_seconds()
        calls, thread_ids = probe.calls, len(probe.thread_ids)
    finally:
        executor.close()
    started = calls * threads if strategy == "create-join" else 0
    pairs = np.where(m["points"] > 0, m["points"] * n, np.nan)
    record: dict[str, Any] = {
        "strategy": strategy, "threads": threads, "particles": n, "points": config.points, "index": index.name,
        "iterations": iterations, **time_stats(m["total"]),
        "phase_median_ms": {p: float(np.median(v)) for p, v in phases.items()},
        "kernel_ms": _median(m["run"]), "overhead_ms": _median(m["total"] - m["run"]),
        "dispatch_ms": _median(m["run"] - m["critical"]),
        "correct_ns_per_pair": _median(m["correct"] * 1e6 / pairs),
        "correct_cpu_ns_per_pair": _median(m["correct_cpu"] * 1e6 / pairs),
        "threads_started": started, "threads_started_per_s": started / wall_s, "thread_ids": thread_ids,
        "py_threads_leaked": threading.active_count() - py_before,
        "os_threads_before": os_before, "os_threads_after": settled_os_threads(os_before),
        "ctx_switches_per_iter": {"voluntary": (ctx1[0] - ctx0[0]) / iterations,
                                  "involuntary": (ctx1[1] - ctx0[1]) / iterations},
        "loadavg_1m": load, "others_cpu_share": others_cpu_share(cpu0, cpu1, wall_s), "wall_s": wall_s,
    }
    if controller is not None:
        misses = controller.misses - misses_before
        record.update(rate_hz=rate_hz, deadline_ms=controller.deadline_ms, deadline_misses=misses,
                      miss_rate=misses / iterations, points_mean=float(np.nanmean(m["points"])))
    return record


class Cell(NamedTuple):
    """One measurement of the study: ``strategy`` (or BASELINE) at ``threads`` with ``particles``."""

    strategy: str
    threads: int
    particles: int


def plan_cells(
    strategies: Sequence[str], threads: Sequence[int], particles: Sequence[int], baseline: bool = False,
) -> list[Cell]:
    """The cells thread_scaling runs, in order (serial only at T = 1: it has no threads to vary)."""
    for s in strategies:
        if s not in STRATEGY_NAMES:
            raise ConfigError(f"strategy: expected one of {', '.join(STRATEGY_NAMES)}, got {s!r}")
    for t in threads:
        if not 1 <= t <= MAX_THREADS:
            raise ConfigError(f"threads: expected 1..{MAX_THREADS}, got {t}")
    if not threads or not particles:
        raise ConfigError("threads and particles: expected at least one value each")
    cells: list[Cell] = []
    for n in particles:
        if baseline:
            cells += [Cell(BASELINE, t, n) for t in threads]
        for s in strategies:
            cells += [Cell(s, t, n) for t in ([1] if s == "serial" else threads)]
    return cells


def thread_scaling(
    index: NeighbourIndex, T_base_camera: F64, steps: Sequence[Step], start_pose: F64, config: FilterConfig,
    strategies: Sequence[str], threads: Sequence[int], particles: Sequence[int], iterations: int,
    baseline_iterations: int = 0, on_record: Callable[[dict[str, Any]], Any] | None = None,
    warmup: int = 20, rate_hz: float | None = None, min_points: int = 50, ceiling_seconds: float = 0.0,
) -> list[dict[str, Any]]:
    """Every cell of ``plan_cells``, as one record each (see the module docstring); ``on_record`` sees
    each as soon as it is measured. ``speedup`` is against T = 1 of the same strategy (or its first
    thread count). With ``baseline_iterations`` > 0 the scipy baseline runs first, at each T, and every
    record gets ``vs_baseline``. With ``ceiling_seconds`` > 0 the two-process ceiling is measured first
    at each particle count (rgbd_mcl.studies.ceiling, a record of its own), and every record at T = 2
    gets ``ceiling_fraction``, its speed-up over that ceiling. ``rate_hz`` runs every cell in real-time
    mode (see run_cell)."""
    records: list[dict[str, Any]] = []
    first: dict[tuple[str, int], float] = {}
    base: dict[tuple[int, int], float] = {}
    ceilings: dict[int, float] = {}
    for cell in plan_cells(strategies, threads, particles, baseline_iterations > 0):
        cfg = replace(config, particles=cell.particles)
        if ceiling_seconds > 0 and cell.particles not in ceilings:
            rec = _ceiling(index, T_base_camera, steps, start_pose, cfg, ceiling_seconds)
            ceilings[cell.particles] = rec["ceiling"]
            records.append(rec)
            if on_record:
                on_record(rec)
        if cell.strategy == BASELINE:
            rec = run_baseline(index, T_base_camera, steps, start_pose, cfg, cell.threads, baseline_iterations)
            base[cell.threads, cell.particles] = rec["median_ms"]
        else:
            rec = run_cell(index, T_base_camera, steps, start_pose, cfg, cell.strategy, cell.threads, iterations,
                           warmup, rate_hz, min_points)
            if (cell.threads, cell.particles) in base:
                rec["vs_baseline"] = base[cell.threads, cell.particles] / rec["median_ms"]
        key = (cell.strategy, cell.particles)
        first.setdefault(key, rec["median_ms"])
        rec["speedup"] = first[key] / rec["median_ms"]
        if cell.threads == 2 and cell.particles in ceilings and cell.strategy != BASELINE:
            rec["ceiling_fraction"] = rec["speedup"] / ceilings[cell.particles]
        records.append(rec)
        if on_record:
            on_record(rec)
    return records


def _ceiling(index: NeighbourIndex, T_base_camera: F64, steps: Sequence[Step], start_pose: F64,
             config: FilterConfig, seconds: float, tracked: int = 20) -> dict[str, Any]:
    """The two-process ceiling on the cells' own work: the particle set after ``tracked`` steps of the
    route from the start pose (a tracking set, as the cells time it, not the wider initial spread),
    scored against the next step's observation."""
    from rgbd_mcl.studies.ceiling import two_process_ceiling

    localizer = Localizer(index.point_map, None, T_base_camera, config, index=index)
    localizer.initialize(start_pose)
    done = min(tracked, len(steps) - 1)
    for step in steps[:done]:
        feed(localizer, step)
    obs = steps[done].sensor
    if not isinstance(obs, Observation):
        raise ConfigError("two-process ceiling: expected steps of sampled observations")
    obs = obs.subset(config.points, np.random.default_rng(0))
    return two_process_ceiling(index, config.sensor, localizer.T_base_camera, obs, localizer.filter.states, seconds)
