"""Small scenes and cameras with known answers, built in code."""

import numpy as np

from rgbd_mcl.geometry import camera_mount
from rgbd_mcl.sim import RGBDCamera, SensorModel
from rgbd_mcl.sim.scene import Material, Pattern, Room, Scene, SceneBuilder, SymmetricRooms, translation

#: No random noise and no quantisation: depths are exact.
EXACT = SensorModel(disparity_step=0.0).noiseless()
ORIGIN = np.array([0.0, 0.0, 0.0])


def wall_scene(distance: float, blocker: bool = False) -> Scene:
    """A wall whose near face is at x = distance (y in [-10, 10], z up to 3 m) and the floor; with
    ``blocker``, a 0.4 m box standing in front of it at x = distance / 2."""
    b = SceneBuilder()
    b.room(Room("box", (-10.0, -10.0), (10.0 + distance, 10.0)), Material((0.5, 0.5, 0.5)))
    b.box(
        (distance, -10.0, 0.0),
        (distance + 0.2, 10.0, 3.0),
        Material((0.8, 0.2, 0.1), (0.1, 0.1, 0.9), Pattern.CHECKER, 0.2),
        "wall",
    )
    if blocker:
        b.box((distance / 2, -0.2, 0.0), (distance / 2 + 0.4, 0.2, 3.0), Material((0.1, 0.8, 0.1)), "blocker")
    return b.build(Material((0.5, 0.5, 0.5)), SymmetricRooms("box", "box", translation(0.0, 0.0)), 0)


def level_camera(scene: Scene, sensor: SensorModel | None = EXACT, height: float = 1.5) -> RGBDCamera:
    """Camera at the origin looking along +x, level: a wall at x = d is at depth d for every pixel."""
    return RGBDCamera(scene, T_base_camera=camera_mount(height, 0.0), sensor=sensor)
