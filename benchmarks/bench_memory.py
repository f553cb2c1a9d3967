"""Memory one particle costs, per state: the figure behind the particle limit (rgbd_mcl._limits).

Each case runs in a fresh process: the quick simulated route with a small set first (kernels compiled,
map indexed, its peak resident memory taken as the base), then with ``--particles`` for a few frames;
the growth of the peak over the extra particles is the cost of one. ``6dof widened`` kidnaps the robot
on the third frame, so that the camera disagrees with the odometry, the motion adaptation predicts the
frame again with wider noise and the set doubles there.

    .venv/bin/python benchmarks/bench_memory.py [--particles 300000] [--iterations 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

BASE_PARTICLES = 20_000

CHILD = """
import json, resource, sys
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.pipeline.config import LocalizerConfig
from rgbd_mcl.pipeline.simulated import RunOptions, localize_route
from rgbd_mcl.sim.world import prepare_world

state, widened, n, base_n, iterations = sys.argv[1], sys.argv[2] == "1", *map(int, sys.argv[3:6])
world = prepare_world(seed=0, quick=True, progress=False)

def run(particles):
    config = FilterConfig(state=state, particles=particles, points=100, seed=0)
    options = RunOptions(LocalizerConfig(config), iterations=iterations, kidnap_at=2 if widened else None)
    return localize_route(world, options)[1]

run(base_n)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
summary = run(n)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"base_kib": base, "peak_kib": peak, "widened_frames": summary["widened_frames"]}))
"""


def measure(state: str, widened: bool, particles: int, iterations: int) -> dict[str, float]:
    out = subprocess.run([sys.executable, "-c", CHILD, state, "1" if widened else "0", str(particles),
                          str(BASE_PARTICLES), str(iterations)], check=True, capture_output=True, text=True)
    figures = json.loads(out.stdout.strip().splitlines()[-1])
    figures["bytes_per_particle"] = (figures["peak_kib"] - figures["base_kib"]) * 1024 / (particles - BASE_PARTICLES)
    return figures


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--particles", type=int, default=300_000)
    p.add_argument("--iterations", type=int, default=3)
    args = p.parse_args()
    print(f"case           particles  peak MiB  widened frames  bytes per particle (above {BASE_PARTICLES:,})")
    for state, widened in (("planar", False), ("6dof", False), ("6dof", True)):
        f = measure(state, widened, args.particles, args.iterations)
        name = state + (" widened" if widened else "")
        print(f"{name:<14} {args.particles:9,}  {f['peak_kib'] / 1024:8.0f}  {f['widened_frames']:14d}  "
              f"{f['bytes_per_particle']:18.0f}", flush=True)


if __name__ == "__main__":
    main()
