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
from pathlib import Path
from typing import Any, NamedTuple, Self

import numpy as np
from scipy.spatial import cKDTree

from rgbd_mcl._likelihood_kernels import log_likelihood as _likelihood_kernel
from rgbd_mcl._random import generator
from rgbd_mcl._types import F64
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.filter import PHASES, FilterConfig, MonteCarloLocalizer
from rgbd_mcl.geometry import planar_from_matrix, wrap_angle
from rgbd_mcl.map.index import NeighbourIndex
from rgbd_mcl.motion_model import odometry_increment
from rgbd_mcl.parallel import STRATEGY_NAMES, Executor, KernelCall, make_executor
from rgbd_mcl.realtime import DeadlineController
from rgbd_mcl.resampling import paper_parents
from rgbd_mcl.runner import Step
from rgbd_mcl.sensor_model import log_likelihood_reference

BASELINE = "scipy-baseline"
#: The paper's largest thread count (Fig. 8).
MAX_THREADS = 16


def _stats(samples_ms: F64) -> dict[str, float]:
    return {"mean_ms": float(np.mean(samples_ms)), "median_ms": float(np.median(samples_ms)),
            "p95_ms": float(np.percentile(samples_ms, 95))}


def _median(values: F64) -> float | None:
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else None


class _Workload:
    """Cycles through the steps; at the end of the route the filter starts again at its start pose."""

    def __init__(self, steps: Sequence[Step]) -> None:
        self.steps = list(steps)
        self.increments = [np.eye(4)] + [odometry_increment(a.T_odom_base, b.T_odom_base)
                                         for a, b in zip(self.steps[:-1], self.steps[1:])]

    def __call__(self, i: int) -> tuple[bool, F64, Any]:
        j = i % len(self.steps)
        return j == 0, self.increments[j], self.steps[j].observation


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

            inner_call = KernelCall(timed, call.args)
        t0 = time.perf_counter()
        self.inner.run(inner_call, start, end)
        dt = time.perf_counter() - t0
        self.calls += 1
        self.thread_ids.update(busy)
        self.run_s += dt
        self.critical_s += max(busy.values()) if busy else math.nan
        if call.kernel is _likelihood_kernel:
            self.correct_s += dt
            self.correct_cpu_s += sum(busy.values()) if busy else math.nan

    def close(self) -> None:
        pass  # the caller closes the executor it made

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


def os_thread_count() -> int | None:
    """Threads of this process as the OS counts them (numba's own pool included); None off Linux."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Threads:"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def pid_max() -> int | None:
    """The kernel's PID limit, which thread ids share (the paper's create/join concern)."""
    try:
        return int(Path("/proc/sys/kernel/pid_max").read_text())
    except (OSError, ValueError):
        return None


def _ctx_switches() -> tuple[int, int]:
    try:
        import resource
    except ImportError:  # not on this platform
        return 0, 0
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_nvcsw, u.ru_nivcsw


def _cpu_seconds() -> tuple[float, float] | None:
    """(CPU seconds the whole machine has been busy, this process's CPU seconds); None off Linux."""
    try:
        ticks = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
        hz = os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError):
        return None
    t = os.times()
    return (sum(ticks) - ticks[3] - ticks[4]) / hz, t.user + t.system  # all but idle and iowait


def others_cpu_share(before: tuple[float, float] | None, after: tuple[float, float] | None,
                     wall_s: float) -> float | None:
    """Share of the machine's CPUs that other processes kept busy between two _cpu_seconds() reads:
    what a thread-scaling figure must be read against on a shared machine (steal time counts)."""
    if before is None or after is None or wall_s <= 0:
        return None
    others = (after[0] - before[0]) - (after[1] - before[1])
    return float(min(max(others / (wall_s * (os.cpu_count() or 1)), 0.0), 1.0))


def _settled_os_threads(before: int | None, wait_s: float = 1.0) -> int | None:
    """The OS thread count, given up to ``wait_s`` to fall back to ``before``: a joined thread may take a
    moment to leave the kernel's list."""
    deadline = time.perf_counter() + wait_s
    count = os_thread_count()
    while before is not None and count is not None and count > before and time.perf_counter() < deadline:
        time.sleep(0.01)
        count = os_thread_count()
    return count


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
    work, n = _Workload(steps), config.particles
    cols = ("total", "run", "critical", "correct", "correct_cpu", "points")
    m = {c: np.full(iterations, np.nan) for c in cols}
    phases = {p: np.empty(iterations) for p in PHASES}
    controller = None if rate_hz is None else DeadlineController(rate_hz, min(min_points, config.points), config.points)
    misses = 0
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    py_before, os_before = threading.active_count(), os_thread_count()
    ctx0, cpu0, t_start = _ctx_switches(), _cpu_seconds(), time.perf_counter()
    executor = make_executor(strategy, threads)
    try:
        probe = _Probe(executor)
        mcl = MonteCarloLocalizer(index, T_base_camera, config, probe)
        for i in range(-warmup, iterations):
            if i == 0:
                probe.calls, probe.thread_ids = 0, set()
                ctx0, cpu0, t_start = _ctx_switches(), _cpu_seconds(), time.perf_counter()
            restart, T_u, obs = work(i)
            if restart:
                mcl.init_tracking(start_pose)
            if controller is not None:
                mcl.config = replace(mcl.config, points=controller.next_points(n))
            probe.clear()
            t0 = time.perf_counter()
            mcl.step(T_u, obs)
            dt = (time.perf_counter() - t0) * 1e3
            points = 0 if obs is None else min(len(obs), mcl.config.points)
            if controller is not None:
                missed = controller.update(dt, points, n)
                misses += int(missed and i >= 0)
            if i < 0:
                continue
            for c, v in zip(cols, (dt, probe.run_s * 1e3, probe.critical_s * 1e3, probe.correct_s * 1e3,
                                   probe.correct_cpu_s * 1e3, points)):
                m[c][i] = v
            for p in PHASES:
                phases[p][i] = mcl.timings_ms[p]
        wall_s = time.perf_counter() - t_start
        ctx1, cpu1 = _ctx_switches(), _cpu_seconds()
        calls, thread_ids = probe.calls, len(probe.thread_ids)
    finally:
        executor.close()
    started = calls * threads if strategy == "create-join" else 0
    pairs = np.where(m["points"] > 0, m["points"] * n, np.nan)
    record: dict[str, Any] = {
        "strategy": strategy, "threads": threads, "particles": n, "points": config.points, "index": index.name,
        "iterations": iterations, **_stats(m["total"]),
        "phase_median_ms": {p: float(np.median(v)) for p, v in phases.items()},
        "kernel_ms": _median(m["run"]), "overhead_ms": _median(m["total"] - m["run"]),
        "dispatch_ms": _median(m["run"] - m["critical"]),
        "correct_ns_per_pair": _median(m["correct"] * 1e6 / pairs),
        "correct_cpu_ns_per_pair": _median(m["correct_cpu"] * 1e6 / pairs),
        "threads_started": started, "threads_started_per_s": started / wall_s, "thread_ids": thread_ids,
        "py_threads_leaked": threading.active_count() - py_before,
        "os_threads_before": os_before, "os_threads_after": _settled_os_threads(os_before),
        "ctx_switches_per_iter": {"voluntary": (ctx1[0] - ctx0[0]) / iterations,
                                  "involuntary": (ctx1[1] - ctx0[1]) / iterations},
        "loadavg_1m": load, "others_cpu_share": others_cpu_share(cpu0, cpu1, wall_s), "wall_s": wall_s,
    }
    if controller is not None:
        record.update(rate_hz=rate_hz, deadline_ms=controller.deadline_ms, deadline_misses=misses,
                      miss_rate=misses / iterations, points_mean=float(np.nanmean(m["points"])))
    return record


def run_baseline(
    index: NeighbourIndex, T_base_camera: F64, steps: Sequence[Step], start_pose: F64, config: FilterConfig,
    threads: int, iterations: int,
) -> dict[str, Any]:
    """The same iteration with scipy and numpy: vectorised prediction, cKDTree likelihood (``workers`` =
    threads), the paper's resampling with numpy's generator."""
    work, tree = _Workload(steps), cKDTree(index.point_map.xyz)
    rng = generator(config.seed, 0xBA5E)
    mcl = MonteCarloLocalizer(index, T_base_camera, config)  # only for its initial distribution
    totals = np.empty(iterations)
    sigma = config.regeneration()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    cpu0, t_start = _cpu_seconds(), time.perf_counter()
    for i in range(-2, iterations):
        restart, T_u, obs = work(i)
        if restart:
            mcl.init_tracking(start_pose)
        t0 = time.perf_counter()
        s, u = mcl.states, planar_from_matrix(T_u)
        noise = u[:, None] + rng.normal(size=s.shape) * config.motion.planar_sigma(u)[:, None]
        c, sn = np.cos(s[2]), np.sin(s[2])
        s[0] += c * noise[0] - sn * noise[1]
        s[1] += sn * noise[0] + c * noise[1]
        s[2] = wrap_angle(s[2] + noise[2])
        sub = obs.subset(config.points, rng)
        loglik = log_likelihood_reference(index.point_map, tree, config.sensor, T_base_camera, sub, s, threads)
        parents, first_new = paper_parents(loglik)
        new = s[:, parents]
        new[:, first_new:] += rng.normal(size=new[:, first_new:].shape) * sigma[:, None]
        mcl.states = new
        if i >= 0:
            totals[i] = (time.perf_counter() - t0) * 1e3
    return {"strategy": BASELINE, "threads": threads, "particles": config.particles, "points": config.points,
            "index": "cKDTree", "iterations": iterations, **_stats(totals), "phase_median_ms": {},
            "loadavg_1m": load, "others_cpu_share": others_cpu_share(cpu0, _cpu_seconds(),
                                                                     time.perf_counter() - t_start)}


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
    warmup: int = 20, rate_hz: float | None = None, min_points: int = 50,
) -> list[dict[str, Any]]:
    """Every cell of ``plan_cells``, as one record each (see the module docstring); ``on_record`` sees
    each as soon as it is measured. ``speedup`` is against T = 1 of the same strategy (or its first
    thread count). With ``baseline_iterations`` > 0 the scipy baseline runs first, at each T, and every
    record gets ``vs_baseline``. ``rate_hz`` runs every cell in real-time mode (see run_cell)."""
    records: list[dict[str, Any]] = []
    first: dict[tuple[str, int], float] = {}
    base: dict[tuple[int, int], float] = {}
    for cell in plan_cells(strategies, threads, particles, baseline_iterations > 0):
        cfg = replace(config, particles=cell.particles)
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
        records.append(rec)
        if on_record:
            on_record(rec)
    return records


class Target(NamedTuple):
    """One of issue #6's speed targets, judged on the records that apply to it."""

    name: str
    met: bool | None  # None: no record of this run applies
    measured: str


def speed_targets(records: Sequence[dict[str, Any]], cores: int) -> list[Target]:
    """The targets of the paper-style study (200 particles x 500 points on 2 threads, the scipy ratio, pool
    scaling, threads above the cores, the 10,000-particle moonshot), judged on median ms per iteration.
    A target no record applies to comes back with ``met`` None."""
    ours = [r for r in records if r["strategy"] != BASELINE]

    def cells(index: str | None = None, particles: int | None = None, threads: int | None = None,
              strategy: str | None = None) -> list[dict[str, Any]]:
        return [r for r in ours if (index is None or r["index"] == index)
                and (particles is None or r["particles"] == particles)
                and (threads is None or r["threads"] == threads)
                and (strategy is None or r["strategy"] == strategy) and r["points"] == 500]

    def fastest(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
        return min(rows, key=lambda r: r["median_ms"]) if rows else None

    out = []
    for index, limit in (("grid", 4.0), ("lookup", 1.0)):
        best = fastest(cells(index, 200, 2))
        out.append(Target(f"{index}, 200 x 500, 2 threads <= {limit:g} ms", None if best is None else
                          best["median_ms"] <= limit, "-" if best is None else
                          f"{best['median_ms']:.2f} ms ({best['strategy']})"))
    ratios = [r for r in cells(particles=200) if "vs_baseline" in r]
    by_t: dict[tuple[str, int], float] = {}  # the fastest strategy's ratio per index and T
    for r in ratios:
        key = (r["index"], r["threads"])
        by_t[key] = max(by_t.get(key, 0.0), r["vs_baseline"])
    out.append(Target(">= 20x the scipy baseline at the same T (200 x 500)", None if not by_t else
                      min(by_t.values()) >= 20.0,
                      ", ".join(f"{i} T={t}: {v:.1f}x" for (i, t), v in sorted(by_t.items()))))
    pool2 = cells(threads=2, strategy="pool")
    out.append(Target("pool speed-up at T = 2 >= 1.85x", None if not pool2 else
                      all(r["speedup"] >= 1.85 for r in pool2),
                      ", ".join(f"{r['index']} N={r['particles']}: {r['speedup']:.2f}x" for r in pool2)))
    costs: list[str] = []
    met_above: list[bool] = []
    for r in cells(strategy="pool"):
        at_cores = cells(r["index"], r["particles"], cores, "pool")
        if r["threads"] > cores and at_cores:
            cost = r["median_ms"] / at_cores[0]["median_ms"] - 1.0
            met_above.append(cost <= 0.05)
            costs.append(f"T={r['threads']}: {cost * 100:+.1f} %")
    out.append(Target(f"pool above {cores} cores costs <= 5 %", all(met_above) if met_above else None,
                      ", ".join(costs) or "-"))
    moon = fastest(cells("lookup", 10_000, 2))
    out.append(Target("moonshot: lookup, 10,000 x 500, 2 threads >= 30 Hz", None if moon is None else
                      moon["median_ms"] <= 1000 / 30, "-" if moon is None else
                      f"{1000 / moon['median_ms']:.1f} Hz ({moon['median_ms']:.1f} ms)"))
    return out
