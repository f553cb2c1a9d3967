"""The kidnapped robot: carried to another room mid-route, with odometry that never noticed.

From frame ``at`` on, the camera sees the apartment from a second route in another room, while the
odometry goes on integrating that route's motion from where the robot was picked up: the increments
are true, the jump is missing. This is the test of failure recovery (rgbd_mcl.mcl.recovery): the filter
must notice that its particles no longer explain what it sees and find the robot again.
"""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

import numpy as np

from rgbd_mcl.datasets.odometry import simulate_wheel_odometry
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import invert, planar_from_matrix
from rgbd_mcl.sim.route import Route, drive
from rgbd_mcl.sim.world import DemoWorld


class KidnapTarget(NamedTuple):
    """Where the robot is put down (x, y, yaw) and what it drives from there; the waypoints follow the
    mapping route, so they are free floor the map has seen."""

    start: tuple[float, float, float]
    waypoints: tuple[tuple[float, float], ...]


#: Kidnap targets by name. ``bedroom``: the end of the demo route, reached early. ``kitchen``: a harder
#: start, facing the side counter, which looks like the main counter seen from 2 m after a quarter turn;
#: the two stay alike until the robot turns some 50 frames later. ``living-room``: the bedroom's twin.
KIDNAP_TARGETS: dict[str, KidnapTarget] = {
    "bedroom": KidnapTarget((4.05, 5.3, np.pi), ((2.6, 5.3), (2.6, 6.9), (4.2, 6.6))),
    "kitchen": KidnapTarget((7.0, 1.3, 0.0), ((9.0, 1.3), (9.0, 3.7), (9.05, 4.5), (9.05, 5.3), (7.6, 5.3))),
    "living-room": KidnapTarget((7.6, 6.9, -np.pi / 2), ((7.6, 5.3), (9.05, 5.3), (9.05, 3.9), (6.9, 3.75))),
}
KIDNAP_NAMES = tuple(KIDNAP_TARGETS)


def target_route(name: str) -> Route:
    """The route the robot drives after being put down at target ``name``."""
    if name not in KIDNAP_TARGETS:
        raise ConfigError(f"kidnap target: expected one of {', '.join(KIDNAP_NAMES)}, got {name!r}")
    target = KIDNAP_TARGETS[name]
    return drive(f"kidnap-{name}", target.start, [("goto", x, y) for x, y in target.waypoints])


def kidnapped_world(world: DemoWorld, at: int, target: str = "bedroom") -> DemoWorld:
    """``world`` with its localization route cut at frame ``at`` (1 <= at < its length) and continued
    by the target's route; the odometry follows the same motion without the jump.

    Frame ``at`` is the first one seen from the new place; odometry reads no motion into it.
    """
    route = world.localization
    if not 1 <= at < len(route):
        raise ConfigError(f"kidnap iteration: expected 1..{len(route) - 1}, got {at}")
    after = target_route(target)
    truth = np.concatenate([route.poses[:at], after.poses])
    # What the wheels measured: the new route's motion, starting from where the robot was picked up.
    T_pickup_put_down = route.T_world_base[at - 1] @ invert(after.T_world_base[0])
    believed = np.concatenate([route.poses[:at], planar_from_matrix(T_pickup_put_down @ after.T_world_base)])
    # The noise is drawn per step in order, so the odometry up to the kidnap is the world's own.
    odometry = simulate_wheel_odometry(believed, world.odometry_noise, world.seed)
    rate = 1.0 / float(route.timestamps[1] - route.timestamps[0])
    kidnapped = Route(f"{route.name}, kidnapped to the {target} at {at}", np.arange(len(truth)) / rate, truth)
    return replace(world, localization=kidnapped, odometry=odometry)
