"""SUN3D's query frames registered to the map by another library (small_gicp), against the reference.

The filter is 2.6-4.4 cm from SUN3D's map-aligned reference, and its simulated odometry, made from that
reference, 1.6 cm. This asks where a registration that is not ours puts each query frame against the map,
and how far the reference, the filter and the odometry each lie from it. small_gicp (Koide et al.) aligns
every query frame to the map on its own, from the reference pose: point-to-point ICP, point-to-plane ICP
and GICP, 1 cm voxels, correspondences within 5 cm. The clouds are built here with numpy from the PNGs,
the intrinsics and the map half's ground truth, not by the package.

    .venv/bin/pip install small-gicp   # not a dependency of the package
    D=../shared/data/sun3d_studyroom
    rgbd-mcl map build $D/map --depth-scale 1000 -o sun3d.ply
    rgbd-mcl odometry simulate $D/query/groundtruth_map_aligned.txt -o sun3d_odom.txt --drift-axis '0 -1 0'
    for s in 0 1 2 3 4; do rgbd-mcl localize $D/query --map sun3d.ply --odometry sun3d_odom.txt \\
        --depth-scale 1000 --groundtruth groundtruth_map_aligned.txt --state 6dof --particles 400 \\
        --points 400 --up y --seed $s --out runs$s; done
    .venv/bin/python benchmarks/bench_reference_icp.py --odometry sun3d_odom.txt \\
        runs*/latest/trajectory_camera.txt [--json icp.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
SUN3D = ROOT.parent / "shared" / "data" / "sun3d_studyroom"
MODELS = ("ICP", "PLANE_ICP", "GICP")


def read_tum(path: Path) -> np.ndarray:
    """Poses (n, 4, 4) of a TUM file."""
    rows = np.loadtxt(path, comments="#", ndmin=2)
    T = np.tile(np.eye(4), (len(rows), 1, 1))
    T[:, :3, :3] = Rotation.from_quat(rows[:, 4:8]).as_matrix()
    T[:, :3, 3] = rows[:, 1:4]
    return T


def depth_cloud(path: Path, K: np.ndarray, step: int = 2, far: float = 4.0) -> np.ndarray:
    """Camera-frame points (m, 3) of every ``step``-th pixel of a millimetre depth PNG, 0 < z < far."""
    z = np.asarray(Image.open(path), np.float64)[::step, ::step] / 1000.0
    v, u = np.mgrid[0 : z.shape[0] * step : step, 0 : z.shape[1] * step : step]
    ok = (z > 0) & (z < far)
    z = z[ok]
    return np.c_[(u[ok] - K[0, 2]) * z / K[0, 0], (v[ok] - K[1, 2]) * z / K[1, 1], z]


def depth_files(split: Path) -> list[Path]:
    lines = (split / "associations.txt").read_text().splitlines()
    return [split / line.split()[3] for line in lines if line.strip() and not line.startswith("#")]


def position_rms_cm(a: np.ndarray, b: np.ndarray) -> float:
    return float(100 * np.sqrt(np.mean(np.sum((a[:, :3, 3] - b[:, :3, 3]) ** 2, axis=1))))


def rotation_rms_deg(a: np.ndarray, b: np.ndarray) -> float:
    R = np.einsum("nji,njk->nik", a[:, :3, :3], b[:, :3, :3])
    return float(np.degrees(np.sqrt(np.mean(Rotation.from_matrix(R).magnitude() ** 2))))


def main() -> int:
    import small_gicp  # type: ignore[import-not-found]  # pip install small-gicp

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", type=Path, nargs="+", help="the filter's trajectory_camera.txt files")
    p.add_argument("--odometry", type=Path, required=True, help="the simulated odometry (TUM)")
    p.add_argument("--data", type=Path, default=SUN3D)
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args()
    K = np.loadtxt(args.data / "camera-intrinsics.txt")
    T_map = read_tum(args.data / "map" / "groundtruth.txt")
    target = np.vstack([depth_cloud(f, K) @ T[:3, :3].T + T[:3, 3]
                        for T, f in zip(T_map, depth_files(args.data / "map"), strict=True)])
    target_cloud, target_tree = small_gicp.preprocess_points(target, downsampling_resolution=0.01, num_threads=2)
    T_ref = read_tum(args.data / "query" / "groundtruth_map_aligned.txt")
    sources = [small_gicp.preprocess_points(depth_cloud(f, K), downsampling_resolution=0.01, num_threads=2)[0]
               for f in depth_files(args.data / "query")]
    filters = {str(run): read_tum(run) for run in args.runs}
    T_odom = read_tum(args.odometry)
    report: dict[str, Any] = {}
    for model in MODELS:
        T_icp = np.array([small_gicp.align(target_cloud, source, target_tree, T0, registration_type=model,
                                           max_correspondence_distance=0.05, num_threads=2,
                                           max_iterations=50).T_target_source
                          for T0, source in zip(T_ref, sources, strict=True)])
        offset = 100 * float(np.linalg.norm(np.mean(T_icp[:, :3, 3] - T_ref[:, :3, 3], axis=0)))
        row = {"reference_cm": position_rms_cm(T_icp, T_ref), "reference_deg": rotation_rms_deg(T_icp, T_ref),
               "mean_offset_cm": offset, "odometry_cm": position_rms_cm(T_odom, T_icp),
               "filter_cm": [position_rms_cm(T, T_icp) for T in filters.values()],
               "filter_deg": [rotation_rms_deg(T, T_icp) for T in filters.values()]}
        report[model] = row
        print(f"{model}: the reference {row['reference_cm']:.2f} cm, {row['reference_deg']:.2f} deg from it (mean "
              f"offset {offset:.2f} cm); the odometry {row['odometry_cm']:.2f} cm; the filter "
              + ", ".join(f"{c:.2f}" for c in row["filter_cm"]) + " cm", flush=True)
    report["filter_vs_reference_cm"] = [position_rms_cm(T, T_ref) for T in filters.values()]
    report["odometry_vs_reference_cm"] = position_rms_cm(T_odom, T_ref)
    print("against the reference: the filter " + ", ".join(f"{c:.2f}" for c in report["filter_vs_reference_cm"])
          + f" cm; the odometry {report['odometry_vs_reference_cm']:.2f} cm")
    if args.json is not None:
        args.json.write_text(json.dumps({"runs": list(filters), **report}, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
