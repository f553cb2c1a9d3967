"""Would a point-to-plane sensor model bring the filter closer to SUN3D's reference? Scipy only.

The filter settles 2.7-3.5 cm off SUN3D's map-aligned reference, and its estimates score higher than the
reference under its own likelihood (bench_reference_fit.py): it follows the peak of its model. This asks
where each candidate model's peak lies. Points of every third query frame are put in the map at their
reference poses, and one rigid correction C, common to all frames, is found that maximises the robust
log-likelihood sum_j log(outlier + (1 - outlier) exp(-cost_j)) of the model (Powell, from the identity).
The figure is how far C moves the cameras: about where a filter following that model would settle.

    cost (distance weight w = 1 / (2 sigma(z)^2), the default SensorModel's; the best of 20 neighbours
    within 8 cm; colour left out, which changed nothing in bench_reference_fit.py):
    point-to-point     w |q - p|^2
    point-to-plane     w ((q - p).n)^2 + eps w |(q - p) - ((q - p).n) n|^2, n the map normal (PCA of
                       the point's 20 nearest map points within 6 cm)

    .venv/bin/python benchmarks/bench_model_optimum.py [--points 1000] [--seed 1] [--json optimum.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
SUN3D = ROOT.parent / "shared" / "data" / "sun3d_studyroom"
K, RADIUS, NORMAL_RADIUS, OUTLIER = 20, 0.08, 0.06, 0.10


def map_normals(xyz: np.ndarray, tree: cKDTree) -> np.ndarray:
    """Unit normals (n, 3): the smallest principal axis of each point's neighbours."""
    _, idx = tree.query(xyz, k=K, distance_upper_bound=NORMAL_RADIUS)
    valid = idx < len(xyz)
    nb = xyz[np.minimum(idx, len(xyz) - 1)]
    count = np.maximum(valid.sum(1), 1)[:, None]
    mean = np.where(valid[..., None], nb, 0.0).sum(1) / count
    d = np.where(valid[..., None], nb - mean[:, None], 0.0)
    _, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", d, d))
    return vectors[:, :, 0]


def main() -> None:
    from rgbd_mcl.datasets import open_dataset
    from rgbd_mcl.mcl.likelihood import SensorModel
    from rgbd_mcl.mcl.observation import sample_observation
    from rgbd_mcl.pipeline.localize import build_map_from_dataset
    from rgbd_mcl.trajectory import read_tum

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--points", type=int, default=1000, help="points per frame")
    p.add_argument("--seed", type=int, default=1, help="seed of the points drawn")
    p.add_argument("--json", help="write the figures here (a new file)")
    args = p.parse_args()
    reference_file = SUN3D / "query" / "groundtruth_map_aligned.txt"
    reference = read_tum(reference_file)
    point_map = build_map_from_dataset(open_dataset(SUN3D / "map", depth_scale=1000.0), voxel=0.02, stride=2)
    xyz = np.asarray(point_map.xyz, np.float64)
    tree = cKDTree(xyz)
    normals = map_normals(xyz, tree)
    query = open_dataset(SUN3D / "query", depth_scale=1000.0, groundtruth=reference_file)
    T_base_camera = np.asarray(query.T_base_camera)
    rng = np.random.default_rng(args.seed)
    sensor = SensorModel()
    world, weight = [], []
    for k, frame in enumerate(query.frames()):
        if k % 3 == 0:
            obs = sample_observation(frame.depth, frame.rgb, query.intrinsics, args.points, rng)
            T = reference.poses[k] @ T_base_camera
            world.append(np.asarray(obs.points, np.float64) @ T[:3, :3].T + T[:3, 3])
            weight.append(0.5 / sensor.depth_sigma(obs.points[:, 2]) ** 2)
    points, w = np.concatenate(world), np.concatenate(weight)
    centre = points.mean(0)
    cameras = np.array([(pose @ T_base_camera)[:3, 3] for pose in reference.poses])

    def moved(params: np.ndarray, q: np.ndarray) -> np.ndarray:
        return (q - centre) @ Rotation.from_rotvec(params[3:]).as_matrix().T + centre + params[:3]

    def negative_log_likelihood(params: np.ndarray, eps: float | None) -> float:
        q = moved(params, points)
        d, idx = tree.query(q, k=K, distance_upper_bound=RADIUS)
        found = np.isfinite(d)
        idx = np.minimum(idx, len(xyz) - 1)
        if eps is None:
            cost = d**2
        else:
            along = np.einsum("nkj,nkj->nk", q[:, None, :] - xyz[idx], normals[idx])
            cost = along**2 + eps * np.maximum(np.where(found, d**2, 0.0) - along**2, 0.0)
        best = np.where(found, cost * w[:, None], np.inf).min(1)
        return float(-np.mean(np.log(OUTLIER + (1.0 - OUTLIER) * np.exp(-best))))

    rows = []
    print(f"{len(points)} points of {len(world)} frames; map {len(xyz)} points")
    for name, eps in (("point-to-point", None), ("point-to-plane, eps 0.1", 0.1), ("point-to-plane, eps 0.3", 0.3)):
        fit = minimize(negative_log_likelihood, np.zeros(6), args=(eps,), method="Powell",
                       options={"xtol": 1e-4, "ftol": 1e-7})
        shift = np.linalg.norm(moved(fit.x, cameras) - cameras, axis=1)
        row = {"model": name, "camera_shift_mean_m": float(shift.mean()), "camera_shift_max_m": float(shift.max()),
               "rotation_deg": float(np.degrees(np.linalg.norm(fit.x[3:]))),
               "gain_nats_per_point": negative_log_likelihood(np.zeros(6), eps) - float(fit.fun)}
        rows.append(row)
        print(f"{name:24s} its optimum moves the cameras {100 * row['camera_shift_mean_m']:.2f} cm on average "
              f"(max {100 * row['camera_shift_max_m']:.2f}), rotation {row['rotation_deg']:.2f} deg, "
              f"{row['gain_nats_per_point']:.4f} nats per point above the reference", flush=True)
    if args.json:
        with open(args.json, "x") as f:
            json.dump({"points_per_frame": args.points, "seed": args.seed, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
