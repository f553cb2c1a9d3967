"""Accuracy and covariance honesty per recording: the README's targets table.

Per recording and seed: ATE RMSE against the reference and the odometry alone's, the share of frames
whose true position lies in the reported 2-sigma ellipse (beside its chi-square expectation) and the
mean NEES (beside the state's dimension). Recordings:

- ``route``: the simulated apartment's 20 m localization route, planar, 200 particles x 300 points, with
  the demo's model (the simulated robot's shipped calibration, rgbd_mcl.sim.calibrations, which read
  apartment 0's ``sim export``, not this route) and with the generic defaults (``route generic``); the seed
  varies the filter (``demo --seed`` varies the apartment too).
- ``sun3d``: the SUN3D study room (../shared/data), 6-DOF, 400 x 400, the lookup index, odometry
  simulated from the reference as the README walkthrough does. The defaults were calibrated on filter
  seeds 0 and 1 of this recording (``rgbd-mcl calibrate``); seeds 2 and up are held out.
- ``export``: ``sim export`` (quick route, camera 0.6 m up, pitched 10 deg) localized from its files
  with ``--base-to-camera``, planar and 6-DOF, each with the calibration the export ships
  (``--config calibration-STATE.yaml``) and with the generic defaults; and the same with ``--slip`` (wheel
  slip on fast turns and doorway thresholds: odometry 45 cm off at the end instead of 20).
  ``--world-seed`` exports another apartment and odometry: 0 is the export the shipped calibration read,
  5 one it never saw.

Global localization is ``benchmarks/bench_global.py --seeds 10``.

    .venv/bin/python benchmarks/bench_accuracy.py [--only route,sun3d,export] [--seeds 10] [--world-seed 5]
        [--json accuracy.json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SUN3D = ROOT.parent / "shared" / "data" / "sun3d_studyroom"
#: Filter seeds of the SUN3D runs that chose the defaults' colour noise and tempering.
SUN3D_CALIBRATION_SEEDS = (0, 1)
KEYS = ("ate_rmse_m", "odometry_ate_rmse_m", "covariance_2sigma_fraction", "covariance_2sigma_expected",
        "nees_mean", "nees_dof")


def _row(recording: str, seed: int, summary: dict[str, Any], **extra: Any) -> dict[str, Any]:
    row = {"recording": recording, "seed": seed, **{k: summary.get(k) for k in KEYS}, **extra}
    print(f"{recording:<16} seed {seed:2d}  ATE {100 * row['ate_rmse_m']:5.2f} cm (odometry "
          f"{100 * row['odometry_ate_rmse_m']:5.2f})  2-sigma {row['covariance_2sigma_fraction']:.2f} "
          f"(expected {row['covariance_2sigma_expected']:.2f})  NEES {row['nees_mean']:6.2f} (dof {row['nees_dof']})"
          + ("  [calibration seed]" if extra.get("calibration_seed") else ""), flush=True)
    return row


def route(seeds: list[int]) -> list[dict[str, Any]]:
    """The simulated route with the demo's model (the simulated robot's shipped calibration, which read
    apartment 0's export, not this route) and with the generic defaults."""
    import dataclasses

    from rgbd_mcl.mcl.filter import FilterConfig
    from rgbd_mcl.pipeline.config import LocalizerConfig, localizer_config_from_file
    from rgbd_mcl.pipeline.simulated import RunOptions, localize_route
    from rgbd_mcl.sim.calibrations import calibration_file
    from rgbd_mcl.sim.world import prepare_world

    world = prepare_world(seed=0, progress=False)
    rows = []
    for name, base in (("route", localizer_config_from_file(calibration_file("planar")).filter),
                       ("route generic", FilterConfig())):
        rows += [_row(name, s, localize_route(world, RunOptions(LocalizerConfig(
            dataclasses.replace(base, seed=s))))[1]) for s in seeds]
    return rows


def sun3d(seeds: list[int]) -> list[dict[str, Any]]:
    from rgbd_mcl.datasets import open_dataset
    from rgbd_mcl.datasets.odometry import OdometryNoise, simulate_odometry
    from rgbd_mcl.mcl.filter import FilterConfig
    from rgbd_mcl.pipeline.config import LocalizerConfig
    from rgbd_mcl.pipeline.localize import build_map_from_dataset, localize
    from rgbd_mcl.trajectory import read_tum

    reference = SUN3D / "query" / "groundtruth_map_aligned.txt"
    point_map = build_map_from_dataset(open_dataset(SUN3D / "map", depth_scale=1000.0), voxel=0.02, stride=2)
    query = open_dataset(SUN3D / "query", depth_scale=1000.0, groundtruth=reference)
    aligned = read_tum(reference)
    odometry = simulate_odometry(aligned, OdometryNoise(drift_axis=(0.0, -1.0, 0.0)), seed=0)
    rows = []
    for s in seeds:
        config = LocalizerConfig(filter=FilterConfig(state="6dof", particles=400, points=400, seed=s), index="lookup")
        summary = localize(query, point_map, config=config, odometry=odometry, initial_pose=aligned.poses[0]).summary
        rows.append(_row("sun3d", s, summary, calibration_seed=s in SUN3D_CALIBRATION_SEEDS))
    return rows


def _rgbd_mcl(*args: str | Path) -> None:
    subprocess.run([sys.executable, "-m", "rgbd_mcl", *map(str, args)], check=True, stdout=subprocess.DEVNULL)


def _export(folder: Path, world_seed: int, *flags: str) -> Path:
    _rgbd_mcl("sim", "export", folder, "-q", "--seed", world_seed, *flags)
    return folder


def _recording(folder: Path) -> list[str | Path]:
    """The files of a ``sim export`` folder, as localize and calibrate take them."""
    return [folder, "--map", folder / "map.ply", "--odometry", folder / "odometry.txt",
            "--base-to-camera", folder / "base_to_camera.txt"]


def _localize(folder: Path, tmp: Path, name: str, state: str, seed: int, *flags: str | Path) -> dict[str, Any]:
    out = tmp / f"{name.replace(' ', '-')}-{seed}.json"
    _rgbd_mcl("localize", *_recording(folder), "--state", state, "--seed", seed, "--out", tmp / "runs",
              "--json", out, "-q", *flags)
    return _row(name, seed, json.loads(out.read_text()))


def export(seeds: list[int], world_seed: int = 0) -> list[dict[str, Any]]:
    """Each export localized with the calibration it ships (``--config``) and with the generic defaults."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for wheels, flags in (("", []), (" slip", ["--slip"])):
            folder = _export(Path(tmp) / f"robot{wheels.strip()}", world_seed, *flags)
            for state in ("planar", "6dof"):
                config = folder / f"calibration-{state}.yaml"
                rows += [_localize(folder, Path(tmp), f"export{wheels} {state}", state, s, "--config", config)
                         for s in seeds]
                rows += [_localize(folder, Path(tmp), f"export{wheels} {state} generic", state, s)
                         for s in seeds]
    return rows


def table(rows: list[dict[str, Any]]) -> None:
    """One line per recording: worst and median ATE, and the covariance figures' ranges over seeds."""
    print("\nrecording         seeds  ATE median / worst   odometry   2-sigma (expected)   NEES mean (dof)")
    for name in dict.fromkeys(r["recording"] for r in rows):
        rs = [r for r in rows if r["recording"] == name]
        ate = np.array([r["ate_rmse_m"] for r in rs]) * 100
        two = [r["covariance_2sigma_fraction"] for r in rs]
        nees = [r["nees_mean"] for r in rs]
        print(f"{name:<16} {len(rs):5d}  {np.median(ate):5.2f} / {ate.max():5.2f} cm   "
              f"{100 * rs[0]['odometry_ate_rmse_m']:5.2f} cm   {min(two):.2f}-{max(two):.2f} "
              f"({rs[0]['covariance_2sigma_expected']:.2f})     {min(nees):.2f}-{max(nees):.2f} ({rs[0]['nees_dof']})")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", default="route,sun3d,export")
    p.add_argument("--seeds", type=int, default=10, help="route seeds (sun3d: 5, export: 3, or fewer if smaller)")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--world-seed", type=int, default=0,
                   help="export: the apartment and odometry seed of sim export (the shipped calibration read 0)")
    args = p.parse_args()
    runs = {"route": (route, args.seeds), "sun3d": (sun3d, min(args.seeds, 5)),
            "export": (lambda seeds: export(seeds, args.world_seed), min(args.seeds, 3))}
    rows: list[dict[str, Any]] = []
    for name in args.only.split(","):
        if name == "sun3d" and not SUN3D.is_dir():
            print(f"sun3d: skipped, no {SUN3D}")
            continue
        fn, n = runs[name]
        t0 = time.perf_counter()
        rows += fn(list(range(n)))
        print(f"{name}: {time.perf_counter() - t0:.0f} s", flush=True)
        if args.json is not None:
            args.json.write_text(json.dumps(rows, indent=2) + "\n")
    table(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
