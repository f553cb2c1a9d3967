"""The ROS 2 node at camera rate, measured from outside: a `sim export` recording (640x480) played through
rclpy at a fixed rate with live stamps (`rgbd-mcl ros2 play --hz H --now`), the node (rclpy on Fast DDS) in
its own process, and an independent rclpy subscriber (no rgbd_mcl import) that times each `amcl_pose` from
its frame's stamp. Prints frames processed per second, stamp-to-pose latency (median, p95) and the node's
CPU share. All traffic stays in a private network namespace (re-run under `unshare -rn` when allowed).

    .venv/bin/python benchmarks/bench_ros2.py --hz 30 --particles 200 --points 300 --loops 3 --json ros2.json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

NETNS = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && "
ROOT = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "rgbd_mcl"]

OBSERVER = r'''
import json, signal, sys, time
import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
rclpy.init()
node = rclpy.create_node("bench_observer")
lat = []
def on_pose(msg):
    lat.append(time.time() - (msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec))
qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
node.create_subscription(PoseWithCovarianceStamped, "/amcl_pose", on_pose, qos)
stop = []
signal.signal(signal.SIGINT, lambda *a: stop.append(1))
print("ready", flush=True)
while not stop:
    rclpy.spin_once(node, timeout_sec=0.01)
json.dump(lat, open(sys.argv[1], "w"))
'''


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_line(proc: subprocess.Popen[str], prefix: str, timeout: float) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        line = proc.stdout.readline() if proc.stdout else ""
        if line.startswith(prefix):
            return
        if not line and proc.poll() is not None:
            raise SystemExit(f"bench_ros2: a process ended before saying {prefix!r}")
    raise SystemExit(f"bench_ros2: no {prefix!r} within {timeout} s")


def recording(folder: Path, frames: int) -> Path:
    if not (folder / "map.ply").exists():
        subprocess.run([*CLI, "sim", "export", str(folder), "--frames", str(frames), "-q"], check=True)
    return folder


def run(args: argparse.Namespace) -> dict[str, object]:
    rec = recording(Path(args.recording), args.frames)
    gt = np.loadtxt(rec / "groundtruth.txt", comments="#")
    mount = np.loadtxt(rec / "base_to_camera.txt", comments="#")
    from rgbd_mcl.geometry import invert, matrix_from_xyz_quat, xyz_quat_from_matrix

    T0 = matrix_from_xyz_quat(gt[0, 1:4], gt[0, 4:]) @ invert(matrix_from_xyz_quat(mount[:3], mount[3:]))
    init = " ".join(f"{v:.9f}" for v in np.concatenate(xyz_quat_from_matrix(T0)))
    work = Path(tempfile.mkdtemp(prefix="bench-ros2-"))
    node = subprocess.Popen([*CLI, "ros2", "--map", str(rec / "map.ply"), "--init", init, "--stats",
                             str(work / "stats.json"), "--ros-args", "-p", f"min_particles:={args.particles}",
                             "-p", f"max_particles:={args.particles}", "-p", f"points:={args.points}",
                             "-p", f"index:={args.index}", "-p", "update_min_d:=0.0", "-p", "update_min_a:=0.0",
                             "-p", f"image_qos:={'reliable' if args.reliable else 'sensor_data'}"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    observer = subprocess.Popen([sys.executable, "-c", OBSERVER, str(work / "latency.json")],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_line(node, "ros2: node", 600)
        wait_line(observer, "ready", 60)
        spy = None if args.profile is None else subprocess.Popen(
            ["py-spy", "record", "-p", str(node.pid), "-o", str(args.profile), "-d", "20", "--nonblocking", "--threads",
             "--format", "raw" if args.profile.suffix == ".txt" else "flamegraph"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        cpu0, t0 = cpu_seconds(node.pid), time.perf_counter()
        subprocess.run([*CLI, "ros2", "play", str(rec), "--hz", str(args.hz), "--now", "--loops", str(args.loops),
                        "--base-to-camera", str(rec / "base_to_camera.txt"), "--discovery-wait", "2.0",
                        *(["--reliable"] if args.reliable else [])],
                       check=True, capture_output=True)
        wall, cpu = time.perf_counter() - t0 - 2.0, cpu_seconds(node.pid) - cpu0
        time.sleep(1.0)
        if spy is not None:
            spy.send_signal(signal.SIGINT)
            spy.wait(timeout=60)
    finally:
        for proc in (observer, node):
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=60)
    stats = json.loads((work / "stats.json").read_text())
    latency = np.asarray(json.loads((work / "latency.json").read_text())) * 1e3
    played = args.loops * len(gt)
    shutil.rmtree(work, ignore_errors=True)
    return {"hz": args.hz, "transports": os.environ.get("FASTDDS_BUILTIN_TRANSPORTS", "DEFAULT"),
            "particles": args.particles, "points": args.points, "index": args.index,
            "frames_played": played, "play_s": wall, "pairs_made": stats["pairs"], "frames_processed": stats["processed"],
            "odometry_wait_ms_median": stats["odometry_wait_ms_median"], "dropped_no_odometry": stats["dropped_no_odometry"], "dropped_behind": stats["dropped_behind"],
            "processed_per_s": stats["processed"] / wall,
            "latency_ms_median": float(np.median(latency)) if latency.size else float("nan"),
            "latency_ms_p95": float(np.percentile(latency, 95)) if latency.size else float("nan"), "poses_received": int(latency.size),
            "node_cpu_share": cpu / wall, "cores": os.cpu_count()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--hz", type=float, default=30.0)
    parser.add_argument("--particles", type=int, default=200)
    parser.add_argument("--points", type=int, default=300)
    parser.add_argument("--index", default="grid")
    parser.add_argument("--loops", type=int, default=3)
    parser.add_argument("--reliable", action="store_true", help="images reliable (default: sensor data, best effort)")
    parser.add_argument("--large-data", action="store_true",
                        help="FASTDDS_BUILTIN_TRANSPORTS=LARGE_DATA for every process (shared memory and TCP for data)")
    parser.add_argument("--profile", type=Path, default=None, help="py-spy flame graph of the node (SVG)")
    parser.add_argument("--frames", type=int, default=60, help="frames of the exported recording")
    parser.add_argument("--recording", default=str(ROOT / "results" / "bench" / "ros2_recording"))
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    if not os.environ.get("BENCH_ROS2_NETNS") and shutil.which("unshare") and subprocess.run(
            ["unshare", "-rn", "true"], check=False, capture_output=True).returncode == 0:
        env = dict(os.environ, BENCH_ROS2_NETNS="1", RMW_IMPLEMENTATION="rmw_fastrtps_cpp")
        command = " ".join(f"'{a}'" for a in [sys.executable, *sys.argv])
        raise SystemExit(subprocess.run(["unshare", "-rn", "sh", "-c", NETNS + command], check=False, env=env).returncode)
    if args.large_data:
        os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = "LARGE_DATA"  # inherited by the node, player and observer
    result = run(args)
    print(f"bench_ros2: {result['frames_processed']}/{result['frames_played']} frames at {args.hz:g} Hz input "
          f"({'reliable' if args.reliable else 'best-effort'} images, Fast DDS transports {result['transports']}), "
          f"{result['processed_per_s']:.1f} processed/s ({args.particles} x {args.points}, {args.index}); "
          f"stamp -> amcl_pose {result['latency_ms_median']:.1f} ms median, {result['latency_ms_p95']:.1f} ms p95 "
          f"({result['poses_received']} poses at the observer); node CPU {100 * result['node_cpu_share']:.0f} % "
          f"of one core ({result['cores']} cores)")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
