"""Accuracy cost of an approximate index against the exact grid: ATE on three sources, same seeds.

For each filter seed, the same run with ``--index grid`` and with ``--index field`` (or ``--approx``):
the simulated 20 m route (``rgbd-mcl demo``, seed = apartment, noise and filter seed), the SUN3D study
room (map build + odometry simulate + ``localize --state 6dof``, as the README's figure) and a
``rgbd-mcl sim export`` recording (quick route, planar). Writes every run's summary and one JSON
with the ATEs, their means and the approximate / exact ratio per source (target: within 10 %).

    .venv/bin/python benchmarks/bench_approximate.py [--seeds 3] [--approx field] [--json approx.json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "rgbd_mcl"]
SUN3D = ROOT.parent / "shared" / "data" / "sun3d_studyroom"
EXACT = "grid"


def _run(cmd: list[str]) -> None:
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def _summary(run: Path) -> dict[str, Any]:
    s = json.loads(((run / "latest").resolve() / "summary.json").read_text(encoding="utf-8"))
    return {"ate_rmse_m": s["ate_rmse_m"], "iteration_ms_median": s["iteration_ms_median"]}


def route(out: Path, index: str, seed: int) -> dict[str, Any]:
    run = out / f"route-{index}-{seed}"
    _run([*CLI, "demo", "--index", index, "--seed", str(seed), "--out", str(run), "--no-plots",
          "--save-particles", "0", "-q"])
    return _summary(run)


def sun3d_inputs(out: Path) -> tuple[Path, Path]:
    ply, odom = out / "sun3d.ply", out / "sun3d-odometry.txt"
    gt = SUN3D / "query" / "groundtruth_map_aligned.txt"
    if not ply.exists():
        _run([*CLI, "map", "build", str(SUN3D / "map"), "--depth-scale", "1000", "-o", str(ply), "-q"])
    if not odom.exists():
        _run([*CLI, "odometry", "simulate", str(gt), "-o", str(odom), "--drift-axis", "0 -1 0"])
    return ply, odom


def sun3d(out: Path, index: str, seed: int) -> dict[str, Any]:
    ply, odom = sun3d_inputs(out)
    run = out / f"sun3d-{index}-{seed}"
    _run([*CLI, "localize", str(SUN3D / "query"), "--map", str(ply), "--odometry", str(odom), "--depth-scale",
          "1000", "--groundtruth", str(SUN3D / "query" / "groundtruth_map_aligned.txt"), "--state", "6dof",
          "--particles", "400", "--points", "400", "--index", index, "--seed", str(seed), "--out", str(run),
          "--no-plots", "--save-particles", "0", "-q"])
    return _summary(run)


def export(out: Path, index: str, seed: int) -> dict[str, Any]:
    robot = out / "robot"
    if not (robot / "map.ply").exists():
        _run([*CLI, "sim", "export", str(robot), "--route", "quick", "-q"])
    run = out / f"export-{index}-{seed}"
    _run([*CLI, "localize", str(robot), "--map", str(robot / "map.ply"), "--odometry", str(robot / "odometry.txt"),
          "--base-to-camera", str(robot / "base_to_camera.txt"), "--groundtruth", str(robot / "groundtruth.txt"),
          "--index", index, "--seed", str(seed), "--out", str(run), "--no-plots", "--save-particles", "0", "-q"])
    return _summary(run)


SOURCES = {"route": route, "sun3d": sun3d, "export": export}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--approx", default="field", help="the approximate index (default field)")
    p.add_argument("--seeds", type=int, default=3, help="filter seeds 0..N-1 per source (default 3)")
    p.add_argument("--only", default=",".join(SOURCES), help=f"comma list of {', '.join(SOURCES)}")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "approximate", help="run folders")
    p.add_argument("--json", type=Path, help="results file (default OUT/approximate.json)")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.json or args.out / "approximate.json"
    results: dict[str, Any] = {"exact": EXACT, "approx": args.approx, "seeds": args.seeds, "sources": {}}
    for name in args.only.split(","):
        if name not in SOURCES:
            p.error(f"--only: expected names from {', '.join(SOURCES)}, got {name!r}")
        rows: dict[str, list[dict[str, Any]]] = {EXACT: [], args.approx: []}
        for seed in range(args.seeds):
            for index, runs in rows.items():  # alternate, so that a change in the load hits both alike
                t0 = time.perf_counter()
                runs.append({"seed": seed, **SOURCES[name](args.out, index, seed), "wall_s": time.perf_counter() - t0})
        mean = {i: sum(r["ate_rmse_m"] for r in rs) / len(rs) for i, rs in rows.items()}
        results["sources"][name] = {"runs": rows, "ate_mean_m": mean, "ratio": mean[args.approx] / mean[EXACT]}
        print(f"{name:7s} ATE mean {EXACT} {100 * mean[EXACT]:.2f} cm, {args.approx} {100 * mean[args.approx]:.2f} cm"
              f" ({mean[args.approx] / mean[EXACT]:.2f}x) over {args.seeds} seeds", flush=True)
        path.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")  # after every source
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
