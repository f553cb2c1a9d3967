"""Which pose the sensor model prefers on SUN3D: the filter's estimate or the reference it is scored on.

The filter settles 2.7-3.5 cm and about 1.5 deg off SUN3D's map-aligned reference. If its estimates scored
lower than the reference under the likelihood, the filter would be failing to find the likelihood's peak
(a tracking defect); if they score higher, the filter tracks its likelihood and the gap is between the
measurement model and the reference. Per third frame: the per-point log-likelihood of the reference pose
and of the estimate, on fresh points (not the filter's), with the default model and without colour.

    .venv/bin/python benchmarks/bench_reference_fit.py [--seed 0] [--points 3000]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
SUN3D = ROOT.parent / "shared" / "data" / "sun3d_studyroom"


def main() -> None:
    from rgbd_mcl.datasets import open_dataset
    from rgbd_mcl.datasets.odometry import OdometryNoise, simulate_odometry
    from rgbd_mcl.map.index import build_index
    from rgbd_mcl.mcl.filter import FilterConfig
    from rgbd_mcl.mcl.likelihood import SensorModel, log_likelihood
    from rgbd_mcl.mcl.observation import sample_observation
    from rgbd_mcl.mcl.state import state_from_matrix
    from rgbd_mcl.pipeline.config import LocalizerConfig
    from rgbd_mcl.pipeline.localize import build_map_from_dataset, localize
    from rgbd_mcl.trajectory import read_tum

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=0, help="the filter's seed (the points scored use seed + 1)")
    p.add_argument("--points", type=int, default=3000, help="points scored per frame")
    args = p.parse_args()
    reference_file = SUN3D / "query" / "groundtruth_map_aligned.txt"
    reference = read_tum(reference_file)
    point_map = build_map_from_dataset(open_dataset(SUN3D / "map", depth_scale=1000.0), voxel=0.02, stride=2)
    query = open_dataset(SUN3D / "query", depth_scale=1000.0, groundtruth=reference_file)
    odometry = simulate_odometry(reference, OdometryNoise(drift_axis=(0.0, -1.0, 0.0)), seed=0)
    config = LocalizerConfig(FilterConfig(state="6dof", particles=400, points=400, seed=args.seed), index="lookup")
    estimate = localize(query, point_map, config=config, odometry=odometry,
                        initial_pose=reference.poses[0]).trajectory.poses
    models = {"default": SensorModel(), "no colour": SensorModel(use_color=False)}
    indexes = {name: build_index("lookup", point_map, m.radius) for name, m in models.items()}
    rng = np.random.default_rng(args.seed + 1)
    gaps: dict[str, list[float]] = {name: [] for name in models}
    print("frame  position error  rotation error  per-point log-likelihood, estimate - reference")
    for k, frame in enumerate(query.frames()):
        if k % 3:
            continue
        obs = sample_observation(frame.depth, frame.rgb, query.intrinsics, args.points, rng)
        states = np.ascontiguousarray(np.stack([state_from_matrix(reference.poses[k], 6),
                                                state_from_matrix(estimate[k], 6)], axis=1))
        line = []
        for name, model in models.items():
            ll = log_likelihood(indexes[name], model, np.asarray(query.T_base_camera), obs, states) / len(obs)
            gaps[name].append(float(ll[1] - ll[0]))
            line.append(f"{name} {ll[1] - ll[0]:+.4f}")
        rotation = Rotation.from_matrix(reference.poses[k][:3, :3].T @ estimate[k][:3, :3]).magnitude()
        error = np.linalg.norm(estimate[k][:3, 3] - reference.poses[k][:3, 3])
        print(f"{k:5d}  {100 * error:11.1f} cm  {np.degrees(rotation):10.2f} deg  {'  '.join(line)}", flush=True)
    for name, values in gaps.items():
        higher = sum(v > 0 for v in values)
        print(f"{name}: the estimate scores higher than the reference on {higher} of {len(values)} frames, "
              f"by {np.mean(values):+.4f} per point on average ({models[name].effective_points * np.mean(values):+.2f} "
              f"at the tempering's {models[name].effective_points:g} effective points)")


if __name__ == "__main__":
    main()
