"""Differential-drive routes through the apartment: ground-truth T_world_base at every camera frame.

A route is a list of actions, driven at constant speeds: ``goto`` turns in place towards a point and
drives straight to it (what a differential-drive base does when steered by hand), ``spin`` turns in place
by an angle (so a mapping run sees walls from every side). Poses are sampled at the camera frame rate.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import matrix_from_planar, wrap_angle
from rgbd_mcl.sim.scene import Scene

#: Camera frame rate (Hz) and base speeds (m/s, rad/s): 4 cm or 3.4 degrees per frame.
RATE_HZ = 10.0
SPEED = 0.4
TURN_RATE = 0.6


class Route(NamedTuple):
    """``timestamps`` (n,) seconds and planar ground-truth poses (n, 3) as x, y (metres), yaw (radians)."""

    name: str
    timestamps: F64
    poses: F64

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @property
    def T_world_base(self) -> F64:
        """Ground truth (n, 4, 4)."""
        return np.asarray(matrix_from_planar(self.poses[:, 0], self.poses[:, 1], self.poses[:, 2]), float)

    @property
    def length(self) -> float:
        """Distance driven, metres."""
        return float(np.hypot(*np.diff(self.poses[:, :2], axis=0).T).sum())

    @property
    def rotation(self) -> float:
        """Total turning, radians."""
        return float(np.abs(wrap_angle(np.diff(self.poses[:, 2]))).sum())

    def keyframes(self, min_distance: float = 0.25, min_angle: float = np.deg2rad(20.0)) -> np.ndarray:
        """Indices of frames at least ``min_distance`` metres or ``min_angle`` radians from the previous
        keyframe: the views worth rendering for a map."""
        keep = [0]
        for i in range(1, len(self)):
            ref, cur = self.poses[keep[-1]], self.poses[i]
            if (
                np.hypot(*(cur[:2] - ref[:2])) >= min_distance
                or abs(wrap_angle(cur[2] - ref[2])) >= min_angle
            ):
                keep.append(i)
        return np.asarray(keep, np.int64)


Action = tuple[str, float, float] | tuple[str, float]


def drive(
    name: str,
    start: tuple[float, float, float],
    actions: Sequence[Action],
    rate_hz: float = RATE_HZ,
    speed: float = SPEED,
    turn_rate: float = TURN_RATE,
) -> Route:
    """Sample a route from ``start`` (x, y, yaw) through ``actions``: ("goto", x, y) or ("spin", radians)."""
    if not (rate_hz > 0 and speed > 0 and turn_rate > 0):
        raise ConfigError("route: expected positive rate, speed and turn rate")
    step_d, step_a = speed / rate_hz, turn_rate / rate_hz
    poses = [np.asarray(start, float)]

    def turn(by: float) -> None:
        n = int(np.ceil(abs(by) / step_a - 1e-9))
        x, y, yaw = poses[-1]
        for k in range(1, n + 1):
            poses.append(np.array([x, y, yaw + by * k / n]))

    for action in actions:
        if action[0] == "spin":
            turn(float(action[1]))
        elif action[0] == "goto":
            x, y, yaw = poses[-1]
            tx, ty = float(action[1]), float(action[2])  # type: ignore[misc]
            dist = float(np.hypot(tx - x, ty - y))
            if dist < 1e-9:
                continue
            turn(float(wrap_angle(np.arctan2(ty - y, tx - x) - yaw)))
            yaw = poses[-1][2]
            n = int(np.ceil(dist / step_d - 1e-9))
            for k in range(1, n + 1):
                poses.append(np.array([x + (tx - x) * k / n, y + (ty - y) * k / n, yaw]))
        else:
            raise ConfigError(f"route action: expected 'goto' or 'spin', got {action[0]!r}")
    p = np.array(poses)
    p[:, 2] = wrap_angle(p[:, 2])
    return Route(name, np.arange(len(p)) / rate_hz, p)


def localization_route(scene: Scene, rate_hz: float = RATE_HZ) -> Route:
    """About 20 m from the hallway through the dining room (around its table) to the bedroom, as in the
    paper's experiment. ``scene`` is the apartment (any seed: the layout is fixed)."""
    del scene  # the layout does not depend on the seed; kept for symmetry with other scenes
    return drive(
        "localization",
        (0.9, 0.7, np.pi / 2),
        [
            ("goto", 1.5, 3.05),
            ("goto", 3.55, 3.05),
            ("goto", 3.55, 0.95),
            ("goto", 6.0, 0.95),
            ("goto", 6.0, 3.55),
            ("goto", 4.05, 3.55),
            ("goto", 4.05, 5.3),
            ("goto", 2.6, 5.3),
            ("goto", 2.6, 6.9),
            ("goto", 4.2, 6.6),
        ],
        rate_hz,
    )


def mapping_route(scene: Scene, rate_hz: float = RATE_HZ) -> Route:
    """A tour of all five rooms with full turns in place, for building the map."""
    del scene
    full = 2.0 * np.pi
    return drive(
        "mapping",
        (0.9, 0.7, np.pi / 2),
        [
            ("spin", full),
            ("goto", 1.5, 3.05),
            ("spin", full),
            ("goto", 3.55, 3.05),
            ("goto", 3.55, 0.95),
            ("spin", full),
            ("goto", 6.0, 0.95),
            ("goto", 6.0, 2.1),
            ("goto", 6.9, 2.1),
            ("goto", 6.9, 1.3),
            ("spin", full),
            ("goto", 9.0, 1.3),
            ("goto", 9.0, 3.7),
            ("spin", full),
            ("goto", 9.05, 4.5),
            ("goto", 9.05, 5.3),
            ("goto", 7.6, 5.3),
            ("spin", full),
            ("goto", 7.6, 6.9),
            ("spin", full),
            ("goto", 9.2, 6.6),
            ("goto", 9.05, 5.3),
            ("goto", 9.05, 3.9),
            ("goto", 6.9, 3.75),
            ("spin", full),
            ("goto", 6.9, 2.1),
            ("goto", 6.0, 2.1),
            ("goto", 6.0, 3.55),
            ("spin", full),
            ("goto", 4.05, 3.55),
            ("goto", 4.05, 5.3),
            ("goto", 2.6, 5.3),
            ("spin", full),
            ("goto", 2.6, 6.9),
            ("spin", full),
            ("goto", 4.2, 6.6),
            ("spin", full),
        ],
        rate_hz,
    )


def quick_route(scene: Scene, rate_hz: float = RATE_HZ) -> Route:
    """A few metres in the hallway and into the dining room, for smoke tests."""
    del scene
    return drive("quick", (0.9, 0.7, np.pi / 2), [("goto", 1.5, 3.05), ("goto", 3.55, 3.05)], rate_hz)
