"""A localization episode in the simulated apartment: the route as filter steps.

Each step renders only the pixels the filter will use (``oversample`` times the points it keeps, since
some pixels have no reading), with a random stream keyed by (seed, frame), so an episode is the same
whichever filter, executor or thread count consumes it.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.color import hsv_from_rgb
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.geometry import matrix_from_planar
from rgbd_mcl.mcl.kernels import generator
from rgbd_mcl.mcl.observation import Observation
from rgbd_mcl.sim.camera import RGBDCamera
from rgbd_mcl.sim.route import Route

_OBSERVE = 0x0B5


def observation_at(camera: RGBDCamera, T_world_base: F64, n_pixels: int, rng: np.random.Generator) -> Observation:
    """The valid points among ``n_pixels`` random pixels seen from T_world_base, with HSV colours."""
    points, rgb = camera.observe(T_world_base, n_pixels, rng)
    return Observation(points, hsv_from_rgb(rgb))


def simulated_steps(
    camera: RGBDCamera, route: Route, odometry: F64, points: int, seed: int = 0, oversample: float = 1.5,
    first: int = 0,
) -> Iterator[Step]:
    """Steps for the frames of ``route`` from ``first`` on; ``odometry`` (n, 3) planar odometry poses."""
    T_true = route.T_world_base
    T_odom = matrix_from_planar(odometry[:, 0], odometry[:, 1], odometry[:, 2])
    n_pixels = max(1, int(np.ceil(points * oversample)))
    for i in range(first, len(route)):
        obs = observation_at(camera, T_true[i], n_pixels, generator(seed, i, _OBSERVE))
        yield Step(float(route.timestamps[i]), T_odom[i], obs, T_true[i])
