"""Localize along a simulated route: the library call behind ``rgbd-mcl demo``.

It wires the simulated world (map, camera, route, odometry) to the filter and returns the per-iteration
records; the caller sees each record as it is made (to write and display it) through ``on_record``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import islice
from typing import Any

import numpy as np

from rgbd_mcl.filter import FilterConfig, MonteCarloLocalizer
from rgbd_mcl.map.free_space import FreeSpace
from rgbd_mcl.map.index import build_index
from rgbd_mcl.parallel import make_executor
from rgbd_mcl.runner import Record, Step, accuracy_summary, run, timing_summary
from rgbd_mcl.sim.episode import simulated_steps
from rgbd_mcl.sim.pipeline import DemoWorld


@dataclass(frozen=True)
class RunOptions:
    """How to localize: the filter, the index, the execution strategy and the start."""

    filter: FilterConfig = field(default_factory=FilterConfig)
    index: str = "grid"
    strategy: str = "serial"
    threads: int = 1
    global_start: bool = False
    iterations: int | None = None


def odometry_ate(world: DemoWorld, n: int | None = None) -> float:
    """RMS position error of odometry alone over the first n frames: the drift the filter must remove."""
    d = world.odometry[:n, :2] - world.localization.poses[:n, :2]
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


def localize_route(
    world: DemoWorld, options: RunOptions, on_record: Callable[[Record, Step], Any] | None = None
) -> tuple[list[Record], dict[str, Any]]:
    """Run the filter along ``world.localization``; returns the records and a summary."""
    cfg = options.filter
    index = build_index(options.index, world.point_map, cfg.sensor.radius)
    steps = islice(simulated_steps(world.camera, world.localization, world.odometry, cfg.points, cfg.seed),
                   options.iterations)
    with make_executor(options.strategy, options.threads) as executor:
        mcl = MonteCarloLocalizer(index, world.camera.T_base_camera, cfg, executor)
        if options.global_start:
            mcl.init_global(FreeSpace.from_map(world.point_map))
        else:
            mcl.init_tracking(world.localization.T_world_base[0])
        records = run(mcl, steps, on_record)
    summary = {
        **accuracy_summary(records),
        "odometry_ate_rmse_m": odometry_ate(world, len(records)),
        "iterations": len(records),
        "particles": cfg.particles,
        "points": cfg.points,
        "index": options.index,
        "strategy": options.strategy,
        "threads": options.threads,
        "seed": cfg.seed,
        "global_start": options.global_start,
        **timing_summary(records),
    }
    return records, summary
