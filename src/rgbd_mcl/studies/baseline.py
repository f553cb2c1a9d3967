"""The same filter written as a Python user would without this package: scipy's cKDTree (whose
``workers`` argument gives it the thread count) and numpy. It is the trusted slow reference for the
likelihood kernel and the baseline the thread-scaling study compares against."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from rgbd_mcl._types import F64
from rgbd_mcl.color import color_distance
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.geometry import planar_from_matrix, wrap_angle
from rgbd_mcl.map.index import NeighbourIndex
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.filter import FilterConfig, ParticleFilter
from rgbd_mcl.mcl.kernels import generator
from rgbd_mcl.mcl.likelihood import SensorModel
from rgbd_mcl.mcl.observation import Observation
from rgbd_mcl.mcl.resampling import paper_parents
from rgbd_mcl.mcl.state import matrices_from_states
from rgbd_mcl.studies.system import cpu_seconds, others_cpu_share
from rgbd_mcl.studies.workload import Workload, time_stats

BASELINE = "scipy-baseline"


def log_likelihood_reference(
    point_map: ColorPointMap, tree: cKDTree, model: SensorModel, T_base_camera: F64, obs: Observation,
    states: F64, workers: int = 1,
) -> F64:
    """The same likelihood written as a Python user would without this package: scipy's cKDTree (on
    ``workers`` threads) and numpy. It is the trusted slow reference for the kernels and the baseline of
    the speed benchmarks."""
    T = matrices_from_states(states) @ T_base_camera
    pts = np.einsum("nij,mj->nmi", T[:, :3, :3], obs.points.astype(np.float64)) + T[:, None, :3, 3]
    dist, idx = tree.query(pts.reshape(-1, 3), k=model.k, distance_upper_bound=model.radius, workers=workers)
    dist, idx = dist.reshape(len(T), len(obs), model.k), idx.reshape(len(T), len(obs), model.k)
    found = np.isfinite(dist)
    safe = np.where(found, idx, 0)
    inv2s2 = 0.5 / model.depth_sigma(obs.points[:, 2]) ** 2
    score = -dist**2 * inv2s2[None, :, None]
    if model.use_color:
        c = color_distance(point_map.hsv[safe], obs.hsv[None, :, None, :])
        score = score - c**2 * (0.5 / model.sigma_color**2)
    best = np.where(found, np.exp(np.where(found, score, 0.0)), 0.0).max(axis=2)
    p = model.outlier + (1.0 - model.outlier) * best
    if model.weighting == "sum":
        return np.log(p.mean(axis=1))
    return np.log(p).sum(axis=1)


def run_baseline(
    index: NeighbourIndex, T_base_camera: F64, steps: Sequence[Step], start_pose: F64, config: FilterConfig,
    threads: int, iterations: int,
) -> dict[str, Any]:
    """The same iteration with scipy and numpy: vectorised prediction, cKDTree likelihood (``workers`` =
    threads), the paper's resampling with numpy's generator."""
    work, tree = Workload(steps), cKDTree(index.point_map.xyz)
    rng = generator(config.seed, 0xBA5E)
    mcl = ParticleFilter(index, T_base_camera, config)  # only for its initial distribution
    totals = np.empty(iterations)
    sigma = config.regeneration()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    cpu0, t_start = cpu_seconds(), time.perf_counter()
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
            "index": "cKDTree", "iterations": iterations, **time_stats(totals), "phase_median_ms": {},
            "loadavg_1m": load, "others_cpu_share": others_cpu_share(cpu0, cpu_seconds(),
                                                                     time.perf_counter() - t_start)}
