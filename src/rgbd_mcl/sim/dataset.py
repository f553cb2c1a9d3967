"""The simulated apartment as a Dataset: frames rendered on demand along a route, with ground truth and
drifting wheel odometry."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.camera import Intrinsics, RGBDFrame
from rgbd_mcl.datasets.odometry import DEFAULT_WHEEL_NOISE, OdometryNoise, simulate_wheel_odometry
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import matrix_from_planar
from rgbd_mcl.sim.apartment import build_apartment
from rgbd_mcl.sim.camera import RGBDCamera
from rgbd_mcl.sim.mapping import render_frames
from rgbd_mcl.sim.route import Route, localization_route, mapping_route, quick_route
from rgbd_mcl.sim.scene import Scene

ROUTES = {"localization": localization_route, "mapping": mapping_route, "quick": quick_route}


class SimulatedApartment:
    """Frames along ``route`` ("localization", "mapping", "quick" or a Route) in the apartment.

    Frame i is rendered with its own random stream (seed, i), so frames are the same however they are
    iterated; ``stride`` renders every stride-th pixel (intrinsics change accordingly).
    """

    def __init__(
        self,
        route: str | Route = "localization",
        seed: int = 0,
        scene: Scene | None = None,
        camera: RGBDCamera | None = None,
        stride: int = 1,
        odometry_noise: OdometryNoise | float = DEFAULT_WHEEL_NOISE,
        workers: int | None = None,
    ) -> None:
        self.scene = scene if scene is not None else build_apartment(seed)
        if isinstance(route, str):
            if route not in ROUTES:
                raise ConfigError(f"route: expected one of {', '.join(ROUTES)}, got {route!r}")
            route = ROUTES[route](self.scene)
        self.route = route
        self.seed = seed
        self.camera = camera if camera is not None else RGBDCamera(self.scene)
        self.stride = stride
        self.workers = workers
        self.name = f"sim-apartment-{route.name}-seed{seed}"
        self.intrinsics: Intrinsics = self.camera.frame_intrinsics(stride)
        self.T_base_camera: F64 = self.camera.T_base_camera
        self._odometry = simulate_wheel_odometry(route.poses, odometry_noise, seed)

    def __len__(self) -> int:
        return len(self.route)

    def frames(self) -> Iterator[RGBDFrame]:
        """Frames in time order, rendered lazily (on a few threads, ahead of the consumer)."""
        return render_frames(
            self.camera,
            self.route.poses,
            self.seed,
            self.stride,
            timestamps=self.route.timestamps,
            workers=self.workers,
        )

    def frame(self, i: int) -> RGBDFrame:
        """Frame i alone, identical to the i-th of ``frames()``."""
        return next(
            render_frames(
                self.camera,
                self.route.poses,
                self.seed,
                self.stride,
                [i],
                timestamps=self.route.timestamps,
                workers=1,
            )
        )

    def timestamps(self) -> F64:
        return self.route.timestamps.copy()

    def groundtruth(self) -> F64:
        """T_world_base (n, 4, 4)."""
        return self.route.T_world_base

    def odometry(self) -> F64:
        """T_odom_base (n, 4, 4); the odometry frame starts at the true start pose."""
        o = self._odometry
        return np.asarray(matrix_from_planar(o[:, 0], o[:, 1], o[:, 2]), float)

    def odometry_planar(self) -> F64:
        """Odometry poses (n, 3) x, y, yaw."""
        return self._odometry.copy()
