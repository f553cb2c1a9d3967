"""Write the simulated robot's shipped configuration (src/rgbd_mcl/sim/calibrations/): ``rgbd-mcl
calibrate`` on apartment 0's ``sim export``, clean wheels and ``--slip``, planar and 6-DOF (7-14 minutes each
on two cores, 44 in all, most of it the search check's global starts). The files name the export they read;
``benchmarks/bench_accuracy.py`` then scores them on what they never read (apartment 5's export, the
demo's route).

    .venv/bin/python benchmarks/calibrate_simulator.py
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from rgbd_mcl.sim import calibrations


def _rgbd_mcl(cwd: Path, *args: str) -> None:
    subprocess.run([sys.executable, "-m", "rgbd_mcl", *args], cwd=cwd, check=True)


def main() -> None:
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        for slip in (False, True):
            folder = f"sim-export-seed{calibrations.SEED}" + ("-slip" if slip else "")
            _rgbd_mcl(tmp, "sim", "export", folder, "-q", "--seed", str(calibrations.SEED),
                      "--voxel", str(calibrations.VOXEL), "--odometry-noise", str(calibrations.ODOMETRY_NOISE),
                      *(["--slip"] if slip else []))
            for state in calibrations.STATES:
                target = calibrations.calibration_file(state, slip)
                written = tmp / target.name
                _rgbd_mcl(tmp, "calibrate", folder, "--map", f"{folder}/map.ply", "--odometry",
                          f"{folder}/odometry.txt", "--base-to-camera", f"{folder}/base_to_camera.txt",
                          "--state", state, "-o", written.name)
                shutil.move(written, target)  # calibrate writes only new files: this one replaces the shipped one
                print(f"wrote {target}", flush=True)


if __name__ == "__main__":
    main()
