"""The simulated apartment recorded as a user's ground robot would record it, in the TUM RGB-D layout.

What ``rgbd-mcl sim export DIR`` writes, every file in a format other tools read:

- ``rgb/NNNNNN.png`` (8-bit RGB) and ``depth/NNNNNN.png`` (16-bit, 5000 units per metre, 0 = no reading),
  indexed by ``rgb.txt`` and ``depth.txt`` (``timestamp path``);
- ``groundtruth.txt``: T_world_camera of every frame (TUM's convention: the camera's pose);
- ``odometry.txt``: drifting wheel odometry of the base, T_odom_base (REP-105);
- ``base_to_camera.txt``: T_base_camera, one line ``x y z qx qy qz qw`` (the camera's mount);
- ``intrinsics.txt``: ``fx fy cx cy width height`` of the depth camera (registered colour);
- ``map.ply``: the apartment's coloured map from its mapping route (optional);
- ``calibration-planar.yaml``, ``calibration-6dof.yaml``: the simulated robot's filter configuration for
  ``localize --config`` (rgbd_mcl.sim.calibrations), with the map when it is at the calibrated voxel and
  the wheels at the calibrated noise.

With ``up`` other than "z" the world (ground truth, odometry frame, map) is rotated so that axis points
up, as SUN3D and many SLAM systems write theirs; the base and camera frames are body frames and do not
change. The map comes from the simulator's own mapping route and camera, whatever mount is exported.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from rgbd_mcl._files import writing_named
from rgbd_mcl._types import F64
from rgbd_mcl.camera import RGBDFrame
from rgbd_mcl.datasets.odometry import DEFAULT_WHEEL_NOISE, WheelSlip, simulate_wheel_odometry
from rgbd_mcl.datasets.tum import TUM_DEPTH_SCALE
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.frames import UpAxis
from rgbd_mcl.geometry import camera_mount, matrix_from_planar, xyz_quat_from_matrix
from rgbd_mcl.map.io import write_ply
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.sim import calibrations
from rgbd_mcl.sim.apartment import build_apartment, door_thresholds
from rgbd_mcl.sim.camera import RGBDCamera
from rgbd_mcl.sim.dataset import ROUTES
from rgbd_mcl.sim.mapping import MapConfig, apartment_map_cached, render_frames
from rgbd_mcl.sim.route import Route
from rgbd_mcl.trajectory import TumWriter

#: The exported robot: the issue's ground robot, camera 0.6 m up and pitched 10 degrees down (the
#: simulator's own demo mount is 12 degrees; the map does not depend on the mount).
EXPORT_HEIGHT_M = 0.6
EXPORT_PITCH_DEG = 10.0


@dataclass(frozen=True)
class ExportOptions:
    """What to export: ``frames`` of ``route`` (all: None) every ``every``-th route pose, rendered at every
    ``stride``-th pixel, from a camera ``height`` metres up pitched ``pitch_deg`` down, in a world whose
    ``up`` axis is given; ``odometry_noise`` a factor on the default wheel noise."""

    route: str = "quick"
    frames: int | None = None
    every: int = 1
    stride: int = 1
    seed: int = 0
    height: float = EXPORT_HEIGHT_M
    pitch_deg: float = EXPORT_PITCH_DEG
    up: str = "z"
    odometry_noise: float = 1.0
    #: Wheel slip on fast turns and doorway thresholds (rgbd_mcl.datasets.odometry.WheelSlip).
    slip: bool = False
    write_map: bool = True
    voxel: float = 0.02


def _line(T: F64) -> str:
    xyz, q = xyz_quat_from_matrix(T)
    return " ".join(f"{v:.9f}" for v in (*xyz, *q))


def _poses(route: Route, options: ExportOptions) -> tuple[F64, F64]:
    """(timestamps, planar poses) of the exported frames."""
    if options.every < 1 or (options.frames is not None and options.frames < 2):
        raise ConfigError("sim export: expected --every >= 1 and --frames >= 2")
    keep = np.arange(0, len(route), options.every)[: options.frames]
    return route.timestamps[keep], route.poses[keep]


def export_recording(folder: str | os.PathLike[str], options: ExportOptions,
                     cache_dir: str | Path | None = None, progress: bool = False) -> dict[str, object]:
    """Write the recording into ``folder`` (new or empty: nothing there is overwritten), frame by frame
    (interrupted, it holds the frames so far), with a progress bar if asked; returns what was written
    (frames, mount, files)."""
    out = Path(folder)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConfigError(f"{out}: exists and is not an empty folder; expected a new folder to export into")
    if options.route not in ROUTES:
        raise ConfigError(f"--route: expected one of {', '.join(ROUTES)}, got {options.route!r}")
    if not (0.0 <= options.odometry_noise <= 10.0):
        raise ConfigError(f"--odometry-noise: expected a factor in [0, 10], got {options.odometry_noise}")
    axis = UpAxis.of(options.up)
    scene = build_apartment(options.seed)
    T_base_camera = camera_mount(options.height, options.pitch_deg)
    camera = RGBDCamera(scene, T_base_camera=T_base_camera)
    full = ROUTES[options.route](scene)
    timestamps, poses = _poses(full, options)
    odometry = simulate_wheel_odometry(poses, DEFAULT_WHEEL_NOISE.scaled(options.odometry_noise)
                                       if options.odometry_noise != 1.0 else DEFAULT_WHEEL_NOISE, options.seed,
                                       slip=WheelSlip() if options.slip else None, thresholds=door_thresholds())
    # the exported world: z-up simulator poses rotated so that options.up points up
    T_world_base = axis.to_map(matrix_from_planar(poses[:, 0], poses[:, 1], poses[:, 2]))
    T_odom_base = axis.to_map(matrix_from_planar(odometry[:, 0], odometry[:, 1], odometry[:, 2]))

    (out / "rgb").mkdir(parents=True, exist_ok=True)
    (out / "depth").mkdir()
    (out / "base_to_camera.txt").write_text(
        f"# T_base_camera (base_link -> camera optical frame): x y z qx qy qz qw; camera {options.height} m "
        f"up, pitched {options.pitch_deg} deg down\n{_line(T_base_camera)}\n")
    k = camera.frame_intrinsics(options.stride)
    (out / "intrinsics.txt").write_text(f"# fx fy cx cy width height (pixels)\n"
                                        f"{k.fx:.6f} {k.fy:.6f} {k.cx:.6f} {k.cy:.6f} {k.width} {k.height}\n")
    frames: Iterable[RGBDFrame] = render_frames(camera, poses, options.seed, options.stride, timestamps=timestamps)
    if progress:
        from tqdm import tqdm

        frames = tqdm(frames, total=len(timestamps), desc="sim export", unit="frame", leave=False)
    # each frame's lines follow its images and are flushed, so an interrupted export is a valid recording
    # of the frames written so far
    with (open(out / "rgb.txt", "w", encoding="utf-8") as rgb_txt,
          open(out / "depth.txt", "w", encoding="utf-8") as depth_txt,
          TumWriter(out / "groundtruth.txt") as groundtruth, TumWriter(out / "odometry.txt") as odometry_txt):
        rgb_txt.write("# colour images: timestamp path\n")
        depth_txt.write("# depth images (5000 per metre): timestamp path\n")
        for i, frame in enumerate(frames):
            name = f"{i:06d}.png"
            with writing_named(out / "rgb" / name):  # a full disk names no file
                Image.fromarray(frame.rgb).save(out / "rgb" / name)
            raw = np.clip(np.round(np.nan_to_num(frame.depth, posinf=0.0) * TUM_DEPTH_SCALE), 0, 65535)
            with writing_named(out / "depth" / name):
                Image.fromarray(raw.astype(np.uint16)).save(out / "depth" / name)
            for index, images in ((rgb_txt, "rgb"), (depth_txt, "depth")):
                index.write(f"{timestamps[i]:.6f} {images}/{name}\n")
                index.flush()
            groundtruth.write(timestamps[i], T_world_base[i] @ T_base_camera)
            odometry_txt.write(timestamps[i], T_odom_base[i])
    files = ["rgb/", "depth/", "rgb.txt", "depth.txt", "groundtruth.txt", "odometry.txt", "base_to_camera.txt",
             "intrinsics.txt"]
    if options.write_map:
        cached = apartment_map_cached(MapConfig(voxel=options.voxel, seed=options.seed), cache_dir)
        m = cached.point_map
        R = axis.R_work_map[:3, :3].T.astype(np.float32)
        write_ply(out / "map.ply", ColorPointMap(m.xyz @ R.T, m.hsv))
        files.append("map.ply")
        if calibrations.fits_export(options.voxel, options.odometry_noise):  # the simulated robot's own model
            for state in calibrations.STATES:
                shipped = calibrations.calibration_file(state, options.slip)
                if shipped.is_file():  # absent only while benchmarks/calibrate_simulator.py first writes it
                    (out / shipped.name).write_bytes(shipped.read_bytes())
                    files.append(shipped.name)
    return {"frames": len(timestamps), "route": options.route, "length_m": float(
        np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()), "T_base_camera": T_base_camera,
        "up": options.up, "files": files,
        "odometry_final_error_m": float(np.hypot(*(odometry[-1, :2] - poses[-1, :2])))}
