"""Scores small cases on the CPU kernels and on the CUDA kernels, writing both to one .npz.

Run as ``python -m tests.gpu.sim_cases OUT.npz`` with NUMBA_ENABLE_CUDASIM=1 in the environment (numba
reads it at import, so tests/gpu/test_correction.py starts this in a subprocess). Tiny on purpose: the
simulator runs every GPU thread as Python.
"""

from __future__ import annotations

import sys
import warnings

import numpy as np

from rgbd_mcl.color import hsv_from_rgb, rgb_from_hsv
from rgbd_mcl.geometry import camera_mount, invert, matrix_from_planar, transform_points
from rgbd_mcl.gpu import CudaCorrection
from rgbd_mcl.gpu._cpu_kernels import best_costs
from rgbd_mcl.map.grid import GridIndex
from rgbd_mcl.map.index import build_index
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.filter import FilterConfig, ParticleFilter
from rgbd_mcl.mcl.likelihood import SensorModel, likelihood_call, log_likelihood
from rgbd_mcl.mcl.observation import Observation
from rgbd_mcl.parallel import make_executor

PARTICLES, POINTS = 8, 20
T_BC = camera_mount(0.5, 15.0)
T_TRUE = matrix_from_planar(0.35, 0.0, 0.05)


def small_map(seed: int = 0) -> ColorPointMap:
    """A 1 m wall and floor on a 2 cm lattice (exact distance ties) with random saturated hues (so the
    hue wrap and the k cut both matter), plus 2000 points repeated with other colours (exact ties at
    the k cut, broken by map index)."""
    rng = np.random.default_rng(seed)
    a, b = np.meshgrid(np.arange(-0.5, 0.5, 0.02), np.arange(0.0, 1.0, 0.02))
    wall = np.stack([np.full(a.size, 1.0), a.ravel(), b.ravel()], 1)
    floor = np.stack([b.ravel(), a.ravel(), np.zeros(a.size)], 1)
    xyz = np.vstack([wall, floor])
    xyz = np.vstack([xyz, xyz[rng.choice(len(xyz), 2000, replace=False)]])
    hsv = np.stack([rng.random(len(xyz)), rng.uniform(0.5, 1.0, len(xyz)), rng.uniform(0.3, 1.0, len(xyz))], 1)
    return ColorPointMap.from_rgb(xyz, rgb_from_hsv(hsv))


def observation(point_map: ColorPointMap, seed: int = 1) -> Observation:
    """POINTS map points seen from T_TRUE with 1 cm noise; hues shifted by up to 0.1 across the wrap."""
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(point_map), POINTS, replace=False)
    pts = transform_points(invert(T_TRUE @ T_BC), point_map.xyz[pick].astype(float))
    hsv = point_map.hsv[pick].astype(np.float64)
    hsv[:, 0] = (hsv[:, 0] + rng.uniform(-0.1, 0.1, POINTS)) % 1.0
    hsv = hsv_from_rgb(rgb_from_hsv(hsv))
    return Observation(pts + rng.normal(0.0, 0.01, pts.shape), hsv)


def states(full: bool, seed: int = 2) -> np.ndarray:
    """PARTICLES poses around T_TRUE (3 cm, 3 degrees): planar (3, N) or quaternion (7, N) rows."""
    rng = np.random.default_rng(seed)
    x, y = 0.35 + rng.normal(0, 0.03, PARTICLES), rng.normal(0, 0.03, PARTICLES)
    yaw = 0.05 + rng.normal(0, 0.05, PARTICLES)
    if not full:
        return np.ascontiguousarray(np.stack([x, y, yaw]))
    roll, pitch = rng.normal(0, 0.03, PARTICLES), rng.normal(0, 0.03, PARTICLES)
    cr, sr, cp, sp = np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    q = np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
                  cr * cp * cy + sr * sp * sy])
    return np.ascontiguousarray(np.vstack([x, y, rng.normal(0, 0.01, PARTICLES), q]))


#: name -> (index, 6-DOF state, sensor model)
CASES = {
    "grid-planar-k5": ("grid", False, SensorModel(k=5)),
    "grid-planar-k1": ("grid", False, SensorModel(k=1)),
    "grid-6dof-k20-sum": ("grid", True, SensorModel(k=20, weighting="sum", outlier=0.05)),
    "grid-6dof-k3-nocolor": ("grid", True, SensorModel(k=3, use_color=False)),
    "gridhash-planar-k2": ("grid-hash", False, SensorModel(k=2)),
    "gridhash-6dof-k20": ("grid-hash", True, SensorModel(k=20)),
    "lookup-planar": ("lookup", False, SensorModel(k=5)),
    "lookup-6dof-sum": ("lookup", True, SensorModel(k=5, weighting="sum", outlier=0.05)),
}


def main(out: str) -> None:
    warnings.simplefilter("ignore", RuntimeWarning)  # the simulator's uint64 hash multiply wraps, as meant
    m = small_map()
    obs = observation(m)
    indexes = {"grid": build_index("grid", m, 0.08), "grid-hash": GridIndex(m, 0.08, max_table_bytes=0),
               "lookup": build_index("lookup", m, 0.08)}
    assert indexes["grid"].mode == "dense" and indexes["grid-hash"].mode == "hash"
    gpu = CudaCorrection()
    results: dict[str, np.ndarray] = {}
    for name, (index_name, full, model) in CASES.items():
        index, s = indexes[index_name], states(full)
        out_gpu = np.full(PARTICLES, np.nan)
        call = likelihood_call(index, model, T_BC, obs, s, out_gpu)
        gpu.log_likelihood(call.args, 0, PARTICLES)
        results[f"{name}/cpu"] = log_likelihood(index, model, T_BC, obs, s)
        results[f"{name}/gpu"] = out_gpu
        arrays, _, T_bc, pts, hsv, inv2s2, radius, k, inv2c2 = call.args[:9]
        cpu_costs = np.empty((PARTICLES, POINTS))
        best_costs(arrays, s, T_bc, pts, hsv, inv2s2, radius, k, inv2c2, cpu_costs)
        results[f"{name}/cpu_costs"] = cpu_costs
        results[f"{name}/gpu_costs"] = gpu.best_costs(arrays, s, T_bc, pts, hsv, inv2s2, radius, k, inv2c2)
    # the executor in a filter: the correction on the device, the rest on the CPU, over two steps
    for strategy, threads in (("serial", 1), ("cuda", 1), ("cuda", 2)):
        with make_executor(strategy, threads) as ex:
            mcl = ParticleFilter(indexes["grid"], T_BC, FilterConfig(particles=PARTICLES, points=POINTS),
                                      executor=ex)
            mcl.init_tracking(T_TRUE)
            for _ in range(2):
                mcl.step(np.eye(4), obs)
            results[f"filter/{strategy}{threads}/states"] = mcl.states.copy()
            results[f"filter/{strategy}{threads}/point_ll"] = mcl.point_log_likelihood.copy()
            calls = ex.correction.calls if strategy == "cuda" else 0  # type: ignore[attr-defined]
            results[f"filter/{strategy}{threads}/device_calls"] = np.array(calls)
    np.savez(out, **results)


if __name__ == "__main__":
    main(sys.argv[1])
