"""Neighbour search find(M, p, R, k): octree, grid and lookup against scipy's cKDTree, single-threaded.

Queries imitate what the sensor model asks: 500 map points seen from one robot pose, transformed by 200
particle poses (the robot's perturbed by about 10 cm and 5 degrees), so queries lie on and near the
surfaces of one view. Prints build time (compilation excluded), memory, the median ns per query over
several repetitions after a warm-up, of ``find`` (output arrays included) and of the bare kernel
(``find_one`` in a compiled loop, as the fused likelihood kernels call it), and the speed-up over cKDTree
measured in the same run. Wall-clock: on a shared machine, compare the ratios, and note the load.

    .venv/bin/python benchmarks/bench_neighbour_search.py [--synthetic] [--radius 0.08] [--queries 100000]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from rgbd_mcl.map import ColorPointMap
from rgbd_mcl.map.index import build_index

POINTS_PER_POSE = 500


def _rectangle(corner: np.ndarray, u: np.ndarray, v: np.ndarray, step: float) -> np.ndarray:
    """Lattice of points (n, 3) on the rectangle corner + s u + t v, s, t in [0, 1)."""
    nu = max(int(np.linalg.norm(u) / step), 1)
    nv = max(int(np.linalg.norm(v) / step), 1)
    s, t = np.meshgrid((np.arange(nu) + 0.5) / nu, (np.arange(nv) + 0.5) / nv, indexing="ij")
    return np.asarray(corner + s.reshape(-1, 1) * u + t.reshape(-1, 1) * v)


def _box(lo: tuple[float, float, float], hi: tuple[float, float, float], step: float) -> list[np.ndarray]:
    """The five visible faces (no bottom) of an axis-aligned box."""
    a, b = np.array(lo, float), np.array(hi, float)
    d = b - a
    ex, ey, ez = np.array([d[0], 0, 0]), np.array([0, d[1], 0]), np.array([0, 0, d[2]])
    return [_rectangle(a + ez, ex, ey, step), _rectangle(a, ex, ez, step), _rectangle(a + ey, ex, ez, step),
            _rectangle(a, ey, ez, step), _rectangle(a + ex, ey, ez, step)]


def synthetic_apartment(step: float = 0.02, seed: int = 0) -> ColorPointMap:
    """A 10 m x 8 m x 2.5 m flat: floor, outer and inner walls, furniture; surfaces sampled every 2 cm."""
    rng = np.random.default_rng(seed)
    h = 2.5
    ex, ey, ez = np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, h])
    o = np.zeros(3)
    parts = [_rectangle(o, 10 * ex, 8 * ey, step)]  # floor
    parts += [_rectangle(o, 10 * ex, ez, step), _rectangle(8 * ey, 10 * ex, ez, step),
              _rectangle(o, 8 * ey, ez, step), _rectangle(10 * ex, 8 * ey, ez, step)]
    # inner walls with door gaps
    parts += [_rectangle(np.array([4.0, 0, 0]), 4.2 * ey, ez, step),
              _rectangle(np.array([4.0, 5.1, 0]), 2.9 * ey, ez, step),
              _rectangle(np.array([4.0, 5.0, 0]), 3.0 * ex, ez, step),
              _rectangle(np.array([7.9, 5.0, 0]), 2.1 * ex, ez, step)]
    for lo, hi in [((0.5, 0.5, 0), (2.5, 1.4, 0.45)), ((1.2, 3.0, 0), (2.4, 3.8, 0.75)),
                   ((0.2, 6.0, 0), (1.0, 7.8, 2.0)), ((5.0, 0.3, 0), (7.0, 2.3, 0.5)),
                   ((8.5, 6.0, 0), (9.8, 7.5, 0.9)), ((5.5, 6.5, 0), (6.5, 7.3, 0.75))]:
        parts += _box(lo, hi, step)
    xyz = np.concatenate(parts)
    xyz += rng.normal(0.0, 0.002, xyz.shape)  # sensor-like noise on a voxel-averaged map
    rgb = rng.integers(0, 256, xyz.shape, dtype=np.uint8)
    return ColorPointMap.from_rgb(xyz.astype(np.float32), rgb)


def load_map(synthetic: bool) -> tuple[ColorPointMap, str]:
    if not synthetic:
        try:
            from rgbd_mcl.sim import apartment_map

            return apartment_map(), "sim.apartment_map()"
        except ImportError as exc:
            print(f"rgbd_mcl.sim.apartment_map unavailable ({exc}); using the synthetic apartment")
    return synthetic_apartment(), "synthetic apartment"


def surface_queries(point_map: ColorPointMap, n_queries: int, seed: int = 1) -> np.ndarray:
    """(n_queries, 3) float32 queries as the sensor model makes them, particle-major.

    One observation: 500 map points in the view of a robot (58 degree field of view, 0.5-4 m, no
    occlusion), seen by 200 particles whose poses are the robot's perturbed by a planar shift of
    N(0, 10 cm) (rms length) and a yaw of N(0, 5 deg) about the robot.
    """
    rng = np.random.default_rng(seed)
    xyz = point_map.xyz.astype(np.float64)
    lo, hi = point_map.bounds
    while True:  # a robot pose that sees enough of the map
        robot = rng.uniform(lo[:2] + 1.0, hi[:2] - 1.0)
        heading = rng.uniform(0, 2 * np.pi)
        rel = xyz[:, :2] - robot
        dist = np.hypot(rel[:, 0], rel[:, 1])
        bearing = np.angle(np.exp(1j * (np.arctan2(rel[:, 1], rel[:, 0]) - heading)))
        seen = np.flatnonzero((dist > 0.5) & (dist < 4.0) & (np.abs(bearing) < np.radians(29)))
        if len(seen) >= POINTS_PER_POSE:
            break
    pts = xyz[rng.choice(seen, POINTS_PER_POSE, replace=False)]
    out = []
    for _ in range(-(-n_queries // POINTS_PER_POSE)):
        a = rng.normal(0.0, np.radians(5.0))
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        moved = pts.copy()
        moved[:, :2] = (pts[:, :2] - robot) @ rot.T + robot + rng.normal(0.0, 0.1 / np.sqrt(2), 2)
        out.append(moved)
    return np.concatenate(out)[:n_queries].astype(np.float32)


def median_ns(fns: dict[str, Callable[[], Any]], n_queries: int, repeats: int) -> dict[str, float]:
    """Median wall time per query in ns of each function, after one warm-up call each. The functions
    take turns in every repetition, so a change in the machine's load hits them all alike."""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for fn in fns.values():
        fn()
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: float(np.median(t)) / n_queries * 1e9 for name, t in times.items()}


def kdtree_nbytes(tree: cKDTree) -> int:
    """cKDTree does not report its memory: data (float64) + index permutation + 72-byte C++ nodes."""
    return int(tree.data.nbytes + tree.indices.nbytes + 72 * tree.size)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--synthetic", action="store_true", help="use the generated apartment, not sim's")
    ap.add_argument("--radius", type=float, default=0.08, help="search radius R in metres")
    ap.add_argument("--queries", type=int, default=100_000)
    ap.add_argument("--k", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)

    from rgbd_mcl.map._find import total_found  # the kernel as fused callers use it

    point_map, source = load_map(args.synthetic)
    q = surface_queries(point_map, args.queries)
    q64 = q.astype(np.float64)
    r, k = args.radius, args.k
    print(f"map: {source}, {len(point_map):,} points; {len(q):,} queries; R = {r} m, k = {k}; 1 thread; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

    t0 = time.perf_counter()
    tree = cKDTree(point_map.xyz.astype(np.float64))
    builds: dict[str, tuple[float, int]] = {"cKDTree": (time.perf_counter() - t0, kdtree_nbytes(tree))}
    timed: dict[str, Callable[[], Any]] = {
        "cKDTree": partial(tree.query, q64, k=k, distance_upper_bound=r, workers=1)}
    indexes: dict[str, Any] = {}
    for name in ("octree", "grid", "lookup"):
        kk = 1 if name == "lookup" else k  # lookup answers at most one neighbour: no k-wide padding
        small = point_map.subset(np.arange(min(2000, len(point_map))))
        build_index(name, small, r).find(q[:10], kk)  # compile (or load the cache) outside the timing
        t0 = time.perf_counter()
        index = indexes[name] = build_index(name, point_map, r)
        builds[name] = (time.perf_counter() - t0, index.nbytes)
        arrays = index.kernel_arrays()
        total_found(arrays, q[:10], r, kk)
        timed[name] = partial(index.find, q, kk)
        timed[name + " kernel"] = partial(total_found, arrays, q, r, kk)
    ns = median_ns(timed, len(q), args.repeats)

    ref_d, ref_i = tree.query(q64, k=k, distance_upper_bound=r, workers=1)
    ref_d, ref_i = ref_d.reshape(len(q), -1), ref_i.reshape(len(q), -1)
    found = np.isfinite(ref_d)
    notes = {"cKDTree": f"query(k={k}, distance_upper_bound=R, workers=1); memory estimated"}
    for name, index in indexes.items():
        res = index.find(q, 1 if name == "lookup" else k)
        if name == "lookup":
            has = found[:, 0]
            hit = (res.counts[has] == 1) & (res.distances[has, 0] <= ref_d[has, 0] * (1 + 1e-6) + 1e-7)
            notes[name] = (f"k=1; true nearest for {hit.mean():.1%} of queries with one, "
                           f"found {res.counts[has].mean():.1%}")
        else:
            same = np.all(np.where(found, ref_i, -1) == res.indices, axis=1).mean()
            notes[name] = f"rows identical to cKDTree: {same:.2%}"

    kd = ns["cKDTree"]
    print(f"{'index':<8} {'build s':>8} {'MB':>7} {'find ns':>8} {'x kd':>6} {'kernel ns':>10} {'x kd':>6}  note")
    for name in ("cKDTree", *indexes):
        build_s, nbytes = builds[name]
        kern = f"{ns[name + ' kernel']:10.0f} {kd / ns[name + ' kernel']:6.1f}" if name in indexes else " " * 17
        print(f"{name:<8} {build_s:8.3f} {nbytes / 1e6:7.1f} {ns[name]:8.0f} {kd / ns[name]:6.1f} {kern}  "
              f"{notes[name]}")
    print(f"queries with >= 1 neighbour: {found[:, 0].mean():.1%}; mean neighbours (capped at k): "
          f"{found.sum(axis=1).mean():.1f}. find: the public call, output arrays included; kernel: "
          "find_one in a compiled loop, as the fused likelihood kernels call it.")
    if args.json is not None:
        rows = {name: {"build_s": builds[name][0], "bytes": builds[name][1], "find_ns": ns[name],
                       "kernel_ns": ns.get(name + " kernel"), "note": notes[name]} for name in ("cKDTree", *indexes)}
        args.json.write_text(json.dumps({"map": source, "points": len(point_map), "queries": len(q), "radius": r,
                                         "k": k, "load": os.getloadavg()[0], "indexes": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
