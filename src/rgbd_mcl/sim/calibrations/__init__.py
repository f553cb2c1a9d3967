"""The simulated robot's own filter configuration, shipped with it as nav2 ships its simulated robot's
parameters: ``rgbd-mcl calibrate`` on apartment 0's ``sim export``, clean wheels and slipping ones,
planar and 6-DOF (``benchmarks/calibrate_simulator.py`` writes these files).

The filter's defaults are fitted to a real camera (SUN3D's Xtion, a 2 cm map); the simulated camera
and wheels are less noisy, so under the defaults the simulator's covariance is several times wider than
its errors. ``demo`` tracks and searches with the file of its robot (recoveries keep the defaults:
rgbd_mcl.cli.demo.robot_model), and ``sim export`` copies the files of its wheels into the recording for
``localize --config`` where its map voxel and odometry noise are the calibrated ones: another camera, map
or odometry needs its own calibration.
"""

from __future__ import annotations

from pathlib import Path

#: The export the calibration read: apartment ``SEED``'s quick route, its map at ``VOXEL`` metres and the
#: default wheel noise (ExportOptions.odometry_noise 1).
SEED = 0
VOXEL = 0.02
ODOMETRY_NOISE = 1.0
STATES = ("planar", "6dof")

_HERE = Path(__file__).resolve().parent


def calibration_file(state: str, slip: bool = False) -> Path:
    """The shipped configuration file for a ``state`` ("planar" or "6dof") on clean or slipping wheels."""
    if state not in STATES:
        raise ValueError(f"state: expected one of {STATES}, got {state!r}")
    return _HERE / ("slip" if slip else "wheels") / f"calibration-{state}.yaml"


def fits_export(voxel: float, odometry_noise: float) -> bool:
    """Whether an export's map and odometry are those the shipped files were calibrated on."""
    return voxel == VOXEL and odometry_noise == ODOMETRY_NOISE
