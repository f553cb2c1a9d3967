"""The case the paper argues RGBD solves: two rooms alike in 2D, told apart by 3D shape and colour.

For frames seen in the first twin room, the observation is scored at the true pose and at its
look-alike in the second room, with and without colour. A positive margin (log-likelihood at the truth
minus at the twin) means the likelihood points to the right room.
"""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.map.index import NeighbourIndex
from rgbd_mcl.mcl.filter import FilterConfig, ParticleFilter
from rgbd_mcl.mcl.kernels import generator
from rgbd_mcl.mcl.likelihood import SensorModel, log_likelihood
from rgbd_mcl.sim.episode import observation_at
from rgbd_mcl.sim.world import DemoWorld


class TwinContrast(NamedTuple):
    """Per-frame log-likelihood margins (truth minus twin), geometry only and with colour."""

    frames: np.ndarray
    geometry_margin: F64
    color_margin: F64


def frames_in_first_twin(world: DemoWorld) -> np.ndarray:
    """Indices of the localization route's frames inside the first twin room."""
    twins = world.scene.symmetric_rooms
    names = world.scene.room_at(world.localization.poses[:, :2])
    return np.array([i for i, n in enumerate(names) if n == twins.first], np.int64)


def twin_contrast(world: DemoWorld, index: NeighbourIndex, points: int = 300, seed: int = 0) -> TwinContrast:
    """Score each first-twin frame at the truth and at the twin pose, with and without colour."""
    twins = world.scene.symmetric_rooms
    frames = frames_in_first_twin(world)
    colour, geometry = SensorModel(), SensorModel(use_color=False)
    margins = np.empty((2, len(frames)))
    for j, i in enumerate(frames):
        truth = world.localization.poses[i]
        obs = observation_at(world.camera, world.localization.T_world_base[i], points, generator(seed, int(i), 7))
        states = np.ascontiguousarray(np.stack([truth, twins.twin_pose(truth)], axis=1))
        for row, model in enumerate((geometry, colour)):
            ll = log_likelihood(index, model, world.camera.T_base_camera, obs, states)
            margins[row, j] = ll[0] - ll[1]
    return TwinContrast(frames, margins[0], margins[1])


def twin_filter_trial(
    world: DemoWorld, index: NeighbourIndex, use_color: bool, frame: int, iterations: int = 20,
    particles: int = 400, seed: int = 0,
) -> float:
    """Half the particles around the truth at ``frame``, half around its twin; after ``iterations`` of
    standing still and looking, the share of the final estimate's cluster that sits in the right room
    (1: resolved, 0: wrong room, ~0.5 undecided)."""
    twins = world.scene.symmetric_rooms
    cfg = FilterConfig(particles=particles, seed=seed, sensor=replace(SensorModel(), use_color=use_color))
    mcl = ParticleFilter(index, world.camera.T_base_camera, cfg)
    truth = world.localization.poses[frame]
    mcl.init_tracking(world.localization.T_world_base[frame], np.array([0.05, 0.05, 0.03]))
    half = particles // 2
    mcl.states[:, half:] = twins.twin_pose(mcl.states[:, half:].T).T
    T = world.localization.T_world_base[frame]
    for it in range(iterations):
        mcl.step(np.eye(4), observation_at(world.camera, T, cfg.points, generator(seed, frame, it, 8)))
    in_right_room = np.hypot(*(mcl.states[:2] - truth[:2, None])) < 1.0
    return float(in_right_room.mean())
