"""The simulated apartment: scene, RGBD camera simulator, routes and the built map (its wheel odometry: rgbd_mcl.datasets.odometry).

This is the package's built-in data: everything is seeded and deterministic, so a demo or test needs no
download. World frame: z up, metres; poses are T_world_base or planar (x, y, yaw).
"""

from rgbd_mcl.sim.apartment import SCENE_VERSION, build_apartment
from rgbd_mcl.sim.camera import DEFAULT_HEIGHT, DEFAULT_TILT_DEG, CameraNoise, RGBDCamera, observe, subsampled
from rgbd_mcl.sim.mapping import (
    MapConfig,
    apartment_map,
    apartment_map_cached,
    build_scene_map,
    render_frames,
)
from rgbd_mcl.sim.route import Route, drive, localization_route, mapping_route, quick_route
from rgbd_mcl.sim.scene import Material, Pattern, Room, Scene, SymmetricRooms

__all__ = [
    "DEFAULT_HEIGHT",
    "DEFAULT_TILT_DEG",
    "SCENE_VERSION",
    "CameraNoise",
    "MapConfig",
    "Material",
    "Pattern",
    "RGBDCamera",
    "Room",
    "Route",
    "Scene",
    "SymmetricRooms",
    "apartment_map",
    "apartment_map_cached",
    "build_apartment",
    "build_scene_map",
    "drive",
    "localization_route",
    "mapping_route",
    "observe",
    "quick_route",
    "render_frames",
    "subsampled",
]
