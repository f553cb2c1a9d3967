"""Everything the demo needs from the simulator, as one value: scene, camera, routes, odometry, map.

No files are written here (the map cache aside); the CLI decides what to save. Later demo stages take a
DemoWorld and localize along ``world.localization`` with ``world.odometry``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.datasets.odometry import DEFAULT_WHEEL_NOISE, OdometryNoise, simulate_wheel_odometry
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.sim.apartment import SCENE_VERSION, build_apartment
from rgbd_mcl.sim.camera import RGBDCamera
from rgbd_mcl.sim.mapping import MapConfig, apartment_map_cached
from rgbd_mcl.sim.route import Route, localization_route, mapping_route, quick_route
from rgbd_mcl.sim.scene import Scene

#: --quick renders half as many mapping keyframes (a coarser but still complete map).
QUICK_MAP = {"min_distance": 0.5, "min_angle_deg": 40.0}


@dataclass(frozen=True)
class DemoWorld:
    """The simulated world of one demo run. ``odometry`` (n, 3) x, y, yaw matches ``localization``."""

    seed: int
    quick: bool
    scene: Scene
    camera: RGBDCamera
    mapping: Route
    localization: Route
    odometry: F64
    odometry_noise: OdometryNoise
    point_map: ColorPointMap
    map_config: MapConfig
    map_cache: Path | None
    map_from_cache: bool
    map_seconds: float

    def config(self) -> dict[str, Any]:
        """What this world was built with, for the run's results folder (JSON-ready)."""
        sm = self.camera.noise
        return {
            "seed": self.seed,
            "quick": self.quick,
            "scene_version": SCENE_VERSION,
            "map": {
                **self.map_config._asdict(),
                "points": len(self.point_map),
                "cache": str(self.map_cache) if self.map_cache else None,
                "from_cache": self.map_from_cache,
                "seconds": round(self.map_seconds, 3),
            },
            "camera": {
                "intrinsics": self.camera.intrinsics._asdict(),
                "T_base_camera": np.round(self.camera.T_base_camera, 9).tolist(),
                "noise": vars(sm),
            },
            "routes": {
                r.name: {"frames": len(r), "length_m": round(r.length, 3), "seconds": float(r.timestamps[-1])}
                for r in (self.mapping, self.localization)
            },
            "odometry_noise": self.odometry_noise._asdict(),
        }


def prepare_world(
    seed: int = 0,
    quick: bool = False,
    voxel: float = 0.02,
    cache_dir: str | Path | None = None,
    use_cache: bool = True,
    progress: bool = False,
    workers: int | None = None,
    odometry_noise: OdometryNoise = DEFAULT_WHEEL_NOISE,
) -> DemoWorld:
    """Build the apartment for ``seed``, its map (cached) and the localization route with odometry;
    ``quick`` takes the short route and a coarser mapping pass."""
    scene = build_apartment(seed)
    config = MapConfig(voxel=voxel, seed=seed, **(QUICK_MAP if quick else {}))  # type: ignore[arg-type]
    start = time.perf_counter()
    cached = apartment_map_cached(config, cache_dir, use_cache, progress, workers)
    seconds = time.perf_counter() - start
    route = quick_route(scene) if quick else localization_route(scene)
    return DemoWorld(
        seed=seed,
        quick=quick,
        scene=scene,
        camera=RGBDCamera(scene),
        mapping=mapping_route(scene),
        localization=route,
        odometry=simulate_wheel_odometry(route.poses, odometry_noise, seed),
        odometry_noise=odometry_noise,
        point_map=cached.point_map,
        map_config=config,
        map_cache=cached.path,
        map_from_cache=cached.from_cache,
        map_seconds=seconds,
    )
