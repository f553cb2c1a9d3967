"""The whole pipeline's rate: ``localize`` on a recording's files, decoding included, frames per second.

Per recording, runs alternate between frames decoded in the loop (``prefetch=0``) and decoded ahead on
a thread of their own (``prefetch=3``, the default), so both see the same machine; per setting it prints
the median frames per second over the repeats and the median milliseconds per frame of each stage
(rgbd_mcl.pipeline.profile.STAGES: decode runs on the prefetching thread, overlapped, and wait is what
it still costs the loop; without prefetching, decoding is the loop's wait). Recordings: the SUN3D study room (../shared/data; 6-DOF, 50
frames) and a ``sim export`` quick route (planar, mounted camera, 142 frames). Filter: 200 particles x
300 points, the exact grid, the pool on two threads (issue #22's workload).

    .venv/bin/python benchmarks/bench_pipeline.py [--repeats 5] [--only sun3d,export] [--json pipeline.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SUN3D = ROOT.parent / "shared" / "data" / "sun3d_studyroom"
PREFETCH = (0, 3)


def recordings(only: set[str], tmp: Path) -> dict[str, dict[str, Any]]:
    """What to localize: the dataset, its map and the run's options, per recording name."""
    from rgbd_mcl.datasets import open_dataset
    from rgbd_mcl.datasets.odometry import OdometryNoise, simulate_odometry
    from rgbd_mcl.frames import transform_from_text
    from rgbd_mcl.map.io import read_map
    from rgbd_mcl.pipeline.localize import build_map_from_dataset
    from rgbd_mcl.trajectory import read_tum

    out: dict[str, dict[str, Any]] = {}
    if "sun3d" in only:
        reference = SUN3D / "query" / "groundtruth_map_aligned.txt"
        aligned = read_tum(reference)
        out["sun3d"] = {
            "dataset": open_dataset(SUN3D / "query", depth_scale=1000.0, groundtruth=reference),
            "map": build_map_from_dataset(open_dataset(SUN3D / "map", depth_scale=1000.0), voxel=0.02, stride=2),
            "state": "6dof", "odometry": simulate_odometry(aligned, OdometryNoise(drift_axis=(0.0, -1.0, 0.0)), seed=0),
            "initial_pose": aligned.poses[0]}
    if "export" in only:
        folder = tmp / "robot"
        subprocess.run([sys.executable, "-m", "rgbd_mcl", "sim", "export", str(folder), "-q"], check=True,
                       stdout=subprocess.DEVNULL)
        mount = transform_from_text(folder / "base_to_camera.txt")
        dataset = open_dataset(folder, T_base_camera=mount)
        truth = dataset.groundtruth()
        assert truth is not None
        out["export"] = {"dataset": dataset, "map": read_map(folder / "map.ply"), "state": "planar",
                         "odometry": read_tum(folder / "odometry.txt"), "initial_pose": truth[0]}
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--only", default="sun3d,export")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args()
    from rgbd_mcl.mcl.filter import FilterConfig
    from rgbd_mcl.pipeline.config import LocalizerConfig
    from rgbd_mcl.pipeline.localize import localize

    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, rec in recordings(set(args.only.split(",")), Path(tmp)).items():
            config = LocalizerConfig(FilterConfig(particles=200, points=300, state=rec["state"]), strategy="pool",
                                     threads=2)
            runs: dict[int, list[dict[str, Any]]] = {k: [] for k in PREFETCH}
            for _ in range(args.repeats + 1):  # the first round warms the caches and is dropped
                for prefetch in PREFETCH:
                    summary = localize(rec["dataset"], rec["map"], config=config, odometry=rec["odometry"],
                                       initial_pose=rec["initial_pose"], prefetch=prefetch).summary
                    runs[prefetch].append(summary)
            for prefetch, summaries in runs.items():
                kept = summaries[1:]
                fps = statistics.median(s["frames_per_s"] for s in kept)
                stages = {k: statistics.median(s["stage_ms_median"][k] for s in kept)
                          for k in kept[0]["stage_ms_median"]}
                row = {"recording": name, "prefetch": prefetch, "frames": kept[0]["frames"], "frames_per_s": fps,
                       "frames_per_s_all": [s["frames_per_s"] for s in kept], "stage_ms_median": stages,
                       "ate_rmse_m": kept[0].get("ate_rmse_m")}
                rows.append(row)
                print(f"{name:7s} prefetch {prefetch}  {fps:5.1f} frames/s  "
                      + "  ".join(f"{k} {v:.1f}" for k, v in stages.items()) + " (ms per frame)", flush=True)
            ratio = rows[-1]["frames_per_s"] / rows[-2]["frames_per_s"]
            print(f"{name:7s} prefetching: {ratio:.2f}x the frames per second of decoding in the loop")
            if args.json is not None:
                args.json.write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
