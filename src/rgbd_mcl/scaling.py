"""The paper's thread-scaling study (sec. V, Fig. 8): response time per iteration against threads.

Every (strategy, threads, particles) cell runs the same fixed workload: the same steps, the same seed,
the same number of iterations after a warm-up, so its figures compare with each other in one run. The
baseline is the same filter written as a Python user would without this package (scipy's cKDTree,
whose ``workers`` argument gives it the same thread count, and numpy).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from rgbd_mcl._random import generator
from rgbd_mcl._types import F64
from rgbd_mcl.filter import PHASES, FilterConfig, MonteCarloLocalizer
from rgbd_mcl.geometry import planar_from_matrix, wrap_angle
from rgbd_mcl.map.index import NeighbourIndex
from rgbd_mcl.motion_model import odometry_increment
from rgbd_mcl.parallel import make_executor
from rgbd_mcl.resampling import paper_parents
from rgbd_mcl.runner import Step
from rgbd_mcl.sensor_model import log_likelihood_reference

BASELINE = "scipy-baseline"


def _stats(samples_ms: F64) -> dict[str, float]:
    return {"mean_ms": float(np.mean(samples_ms)), "median_ms": float(np.median(samples_ms)),
            "p95_ms": float(np.percentile(samples_ms, 95))}


class _Workload:
    """Cycles through the steps; at the end of the route the filter starts again at its start pose."""

    def __init__(self, steps: Sequence[Step]) -> None:
        self.steps = list(steps)
        self.increments = [np.eye(4)] + [odometry_increment(a.T_odom_base, b.T_odom_base)
                                         for a, b in zip(self.steps[:-1], self.steps[1:])]

    def __call__(self, i: int) -> tuple[bool, F64, Any]:
        j = i % len(self.steps)
        return j == 0, self.increments[j], self.steps[j].observation


def run_cell(
    index: NeighbourIndex, T_base_camera: F64, steps: Sequence[Step], start_pose: F64, config: FilterConfig,
    strategy: str, threads: int, iterations: int, warmup: int = 20,
) -> dict[str, Any]:
    """Time ``iterations`` filter iterations (after ``warmup``) with one strategy and thread count."""
    work = _Workload(steps)
    totals, phases = np.empty(iterations), {p: np.empty(iterations) for p in PHASES}
    with make_executor(strategy, threads) as executor:
        mcl = MonteCarloLocalizer(index, T_base_camera, config, executor)
        for i in range(-warmup, iterations):
            restart, T_u, obs = work(i)
            if restart:
                mcl.init_tracking(start_pose)
            t0 = time.perf_counter()
            mcl.step(T_u, obs)
            dt = (time.perf_counter() - t0) * 1e3
            if i >= 0:
                totals[i] = dt
                for p in PHASES:
                    phases[p][i] = mcl.timings_ms[p]
    return {"strategy": strategy, "threads": threads, "particles": config.particles, "points": config.points,
            "index": index.name, "iterations": iterations, **_stats(totals),
            "phase_median_ms": {p: float(np.median(v)) for p, v in phases.items()}}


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
            "index": "cKDTree", "iterations": iterations, **_stats(totals), "phase_median_ms": {}}


def thread_scaling(
    index: NeighbourIndex, T_base_camera: F64, steps: Sequence[Step], start_pose: F64, config: FilterConfig,
    strategies: Sequence[str], threads: Sequence[int], particles: Sequence[int], iterations: int,
    baseline_iterations: int = 0, on_record: Callable[[dict[str, Any]], Any] | None = None,
) -> list[dict[str, Any]]:
    """Every strategy x thread count x particle count; ``speedup`` is against T = 1 of the same strategy
    (or its first thread count). With ``baseline_iterations`` > 0 the scipy baseline runs too, at each T,
    and every record gets ``vs_baseline``: the baseline's median over ours at the same T."""
    records: list[dict[str, Any]] = []
    for n in particles:
        cfg = replace(config, particles=n)
        base: dict[int, float] = {}
        if baseline_iterations > 0:
            for t in threads:
                rec = run_baseline(index, T_base_camera, steps, start_pose, cfg, t, baseline_iterations)
                base[t] = rec["median_ms"]
                rec["speedup"] = base[threads[0]] / rec["median_ms"]
                records.append(rec)
                if on_record:
                    on_record(rec)
        for strategy in strategies:
            first = None
            for t in ([1] if strategy == "serial" else threads):
                rec = run_cell(index, T_base_camera, steps, start_pose, cfg, strategy, t, iterations)
                first = first or rec["median_ms"]
                rec["speedup"] = first / rec["median_ms"]
                if t in base:
                    rec["vs_baseline"] = base[t] / rec["median_ms"]
                records.append(rec)
                if on_record:
                    on_record(rec)
    return records
