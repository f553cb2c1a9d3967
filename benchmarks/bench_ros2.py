"""The ROS 2 node's throughput on loopback DDS: 640x480 depth + colour played at a fixed rate, the node
in its own process (images best effort, as ROS 2 sensor data), frames dropped and latency from an image's
arrival to its /amcl_pose, per index and rate.

    .venv/bin/python benchmarks/bench_ros2.py --hz 30,10 --index lookup,grid --loops 4 --json ros2.json

Uses the SUN3D study room next to the repository (../shared/data): its map is built once into
results/bench-ros2/; odometry is simulated from the aligned ground truth.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "sun3d_studyroom"


def run(cmd: list[str], **kw: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw)  # type: ignore[call-overload]


def prepare(folder: Path) -> tuple[Path, Path, str]:
    folder.mkdir(parents=True, exist_ok=True)
    cli = [sys.executable, "-m", "rgbd_mcl"]
    map_path, odom = folder / "sun3d.ply", folder / "odom.txt"
    if not map_path.exists():
        run([*cli, "map", "build", str(DATA / "map"), "--depth-scale", "1000", "-o", str(map_path), "-q"])
    if not odom.exists():
        run([*cli, "odometry", "simulate", str(DATA / "query" / "groundtruth_map_aligned.txt"), "-o", str(odom),
             "--drift-axis", "0 -1 0"])
    first = next(line for line in (DATA / "query" / "groundtruth_map_aligned.txt").read_text().splitlines()
                 if line.strip() and not line.startswith("#"))
    return map_path, odom, " ".join(first.split()[1:])


def cell(map_path: Path, odom: Path, init: str, index: str, hz: float, loops: int, folder: Path,
         particles: int, points: int) -> dict[str, object]:
    params = folder / f"params-{index}-{hz:g}.yaml"
    params.write_text(f"rgbd_mcl:\n  ros__parameters:\n    map: {map_path}\n    state: 6dof\n    index: {index}\n"
                      f"    particles: {particles}\n    points: {points}\n    initial_pose: \"{init}\"\n")
    stats = folder / f"stats-{index}-{hz:g}.json"
    node = subprocess.Popen([sys.executable, "-m", "rgbd_mcl", "ros2", "--params", str(params), "--stats", str(stats)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert node.stdout is not None
    for line in node.stdout:  # ready once the map is indexed and the kernels are loaded
        if line.startswith("ros2: node"):
            break
    play = run([sys.executable, "-m", "rgbd_mcl", "ros2", "play", str(DATA / "query"), "--depth-scale", "1000",
                "--odometry", str(odom), "--hz", f"{hz:g}", "--loops", str(loops)])
    time.sleep(1.0)
    node.send_signal(2)
    node.wait(timeout=20)
    result = json.loads(stats.read_text())
    sent = int(play.stdout.split("ros2 play: ")[1].split()[0])
    return {"index": index, "hz": hz, "frames": sent, **result,
            "lost_or_dropped": sent - int(result["processed"])}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--hz", default="30,10")
    parser.add_argument("--index", default="lookup,grid")
    parser.add_argument("--loops", type=int, default=4, help="plays of the 50-frame query visit per cell")
    parser.add_argument("--particles", type=int, default=200)
    parser.add_argument("--points", type=int, default=300)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    if not DATA.is_dir():
        print(f"bench_ros2: the SUN3D recording is not at {DATA}", file=sys.stderr)
        return 2
    os.environ.setdefault("ROS_DOMAIN_ID", "77")
    if not os.environ.get("CYCLONEDDS_URI"):
        from rgbd_mcl.ros2.dds import loopback_config

        os.environ["CYCLONEDDS_URI"] = loopback_config()
    folder = ROOT / "results" / "bench-ros2"
    map_path, odom, init = prepare(folder)
    print(f"{'index':<8}{'Hz':>5}{'frames':>8}{'done':>6}{'behind':>8}{'lost':>6}{'lat med ms':>12}{'p95 ms':>9}")
    rows = []
    for hz in (float(v) for v in args.hz.split(",")):
        for index in args.index.split(","):
            r = cell(map_path, odom, init, index, hz, args.loops, folder, args.particles, args.points)
            rows.append(r)
            lost = int(r["lost_or_dropped"]) - int(r["dropped_behind"])  # type: ignore[arg-type]
            print(f"{index:<8}{hz:>5g}{r['frames']:>8}{r['processed']:>6}{r['dropped_behind']:>8}{lost:>6}"
                  f"{r['latency_ms_median'] or float('nan'):>12.1f}{r['latency_ms_p95'] or float('nan'):>9.1f}", flush=True)
            if args.json:
                args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
