"""Scenes, maps, frames and routes with known answers, built in code and shared by the test modules.

Imported as ``tests.builders`` (tests/ is a package, so pytest puts the repository root on the path).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from rgbd_mcl.camera import Intrinsics, RGBDFrame
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.geometry import camera_mount, invert, matrix_from_planar, transform_points
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.observation import Observation
from rgbd_mcl.pipeline.localize import build_map_from_dataset
from rgbd_mcl.sim import CameraNoise, RGBDCamera
from rgbd_mcl.sim.scene import Material, Pattern, Room, Scene, SceneBuilder, SymmetricRooms, translation

# ---------------------------------------------------------------------------------- a wall and a floor


def wall_map(seed: int = 0) -> ColorPointMap:
    """A 4 m x 2.5 m wall at x = 3 with red and blue halves, and a floor, sampled every 2 cm."""
    ys, zs = np.meshgrid(np.arange(-2, 2, 0.02), np.arange(0, 2.5, 0.02))
    wall = np.stack([np.full(ys.size, 3.0), ys.ravel(), zs.ravel()], 1)
    xs, ys2 = np.meshgrid(np.arange(0, 3, 0.02), np.arange(-2, 2, 0.02))
    floor = np.stack([xs.ravel(), ys2.ravel(), np.zeros(xs.size)], 1)
    rgb = np.where(wall[:, 1:2] > 0, [[220, 30, 30]], [[30, 30, 220]])
    return ColorPointMap.from_rgb(np.vstack([wall, floor]), np.vstack([rgb, np.full((len(floor), 3), 128)]))


def observe(point_map: ColorPointMap, T_world_base, T_base_cam, n=300, seed=0):
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(point_map), n, replace=False)
    pts_cam = transform_points(invert(T_world_base @ T_base_cam), point_map.xyz[pick].astype(float))
    return Observation(pts_cam + rng.normal(0, 0.003, pts_cam.shape), point_map.hsv[pick])


def steps_towards_wall(m, T_bc, n=15):
    """The robot drives 0.5 m towards the wall; odometry over-reads the distance by 10 %."""
    out = []
    for i in range(n):
        T_true = matrix_from_planar(0.5 + 0.03 * i, 0.05 * np.sin(i / 3), 0.02 * i)
        T_odom = matrix_from_planar(0.5 + 0.033 * i, 0.05 * np.sin(i / 3), 0.02 * i)
        out.append(Step(float(i), T_odom, observe(m, T_true, T_bc, seed=i), T_true))
    return out



# ---------------------------------------------------------------------------- a ray-cast room dataset


ROOM = np.array([4.0, 3.0, 2.5])  # an axis-aligned box room [0, ROOM], z up, metres
K = Intrinsics(48.0, 48.0, 31.5, 23.5, 64, 48)
T_BC = camera_mount(1.0, 10.0)
PALETTE = np.array(
    [
        [200, 40, 40],
        [40, 160, 60],
        [50, 60, 200],
        [220, 200, 40],
        [180, 180, 180],
        [120, 40, 160],
        [30, 150, 160],
    ],
    np.uint8,
)


def room_color(p: np.ndarray) -> np.ndarray:
    """Colour of surface points (m, 3): 40 cm patches of a 7-colour palette."""
    cell = np.floor(p / 0.4).astype(np.int64)
    return PALETTE[(cell[:, 0] + 3 * cell[:, 1] + 5 * cell[:, 2]) % len(PALETTE)]


def render(T_world_camera: np.ndarray, intrinsics: Intrinsics = K) -> tuple[np.ndarray, np.ndarray]:
    """Depth (h, w) metres and colour (h, w, 3) of the room seen from an optical camera pose."""
    v, u = np.mgrid[0 : intrinsics.height, 0 : intrinsics.width]
    rays = np.stack(
        [(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones(u.shape)], axis=-1
    ).reshape(-1, 3)
    d = rays @ T_world_camera[:3, :3].T
    o = T_world_camera[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_axis = np.where(d > 0, (ROOM - o) / d, np.where(d < 0, -o / d, np.inf))
    t = t_axis.min(axis=1)  # the wall each ray leaves the box through; rays have unit optical z
    hit = o + t[:, None] * d
    return t.reshape(intrinsics.height, intrinsics.width).astype(np.float32), room_color(hit).reshape(
        intrinsics.height, intrinsics.width, 3
    )


class FakeRoom:
    """A Dataset over ``poses`` T_world_base (n, 4, 4), rendered on demand, 10 Hz."""

    def __init__(
        self, poses: np.ndarray, *, odometry: np.ndarray | None = None, blank: tuple[int, ...] = ()
    ) -> None:
        self.name = "fake-room"
        self.intrinsics = K
        self.T_base_camera = T_BC
        self._poses = np.asarray(poses)
        self._odometry = odometry
        self._blank = set(blank)
        self.rendered = 0

    def __len__(self) -> int:
        return len(self._poses)

    def timestamps(self) -> np.ndarray:
        return 0.1 * np.arange(len(self))

    def frames(self) -> Iterator[RGBDFrame]:
        for i, T in enumerate(self._poses):
            depth, rgb = render(T @ T_BC)
            self.rendered += 1
            if i in self._blank:
                depth = np.zeros_like(depth)
            yield RGBDFrame(0.1 * i, depth, rgb)

    def groundtruth(self) -> np.ndarray:
        return self._poses.copy()

    def odometry(self) -> np.ndarray | None:
        return self._odometry


def route(n: int = 25) -> np.ndarray:
    """A gentle arc through the room, T_world_base (n, 4, 4)."""
    s = np.linspace(0.0, 1.0, n)
    return matrix_from_planar(1.0 + 1.5 * s, 1.2 + 0.4 * np.sin(2 * s), 0.3 * s)


def build_room_map() -> ColorPointMap:
    """The room's map, built from frames on a separate mapping path (turning on the spot)."""
    yaws = np.linspace(-np.pi, np.pi, 24, endpoint=False)
    poses = np.concatenate([matrix_from_planar(np.full(24, x), np.full(24, 1.5), yaws) for x in (1.2, 2.8)])
    highK = Intrinsics(96.0, 96.0, 63.5, 47.5, 128, 96)
    frames = []
    for T in poses:
        depth, rgb = render(T @ T_BC, highK)
        frames.append(RGBDFrame(0.0, depth, rgb))

    class Mapping(FakeRoom):
        def frames(self) -> Iterator[RGBDFrame]:
            return iter(frames)

    ds = Mapping(poses)
    ds.intrinsics = highK
    return build_map_from_dataset(ds, voxel=0.03)



# -------------------------------------------------------------------------------- simulator scenes


#: No random noise and no quantisation: depths are exact.
EXACT = CameraNoise(disparity_step=0.0).noiseless()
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


def level_camera(scene: Scene, sensor: CameraNoise | None = EXACT, height: float = 1.5) -> RGBDCamera:
    """Camera at the origin looking along +x, level: a wall at x = d is at depth d for every pixel."""
    return RGBDCamera(scene, T_base_camera=camera_mount(height, 0.0), noise=sensor)
