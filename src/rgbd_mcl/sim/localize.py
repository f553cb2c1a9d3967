"""Localize along a simulated route: the library call behind ``rgbd-mcl demo``.

It wires the simulated world (map, camera, route, odometry) to the filter and returns the per-iteration
records; the caller sees each record as it is made (to write and display it) through ``on_record``.
With ``kidnap_at`` the robot is carried to another room at that iteration (rgbd_mcl.sim.kidnap), and with
``recovery`` the filter runs augmented MCL (rgbd_mcl.recovery) to find it again.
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
from rgbd_mcl.recovery import AugmentedRecovery, RecoveryConfig, recovered_after
from rgbd_mcl.runner import Record, Step, accuracy_summary, run, timing_summary
from rgbd_mcl.sim.episode import simulated_steps
from rgbd_mcl.sim.kidnap import kidnapped_world
from rgbd_mcl.sim.pipeline import DemoWorld

#: A kidnapping counts as recovered once the error stays below this (m) for RECOVERY_HOLD iterations.
RECOVERY_ERROR_M = 0.2
RECOVERY_HOLD = 10


@dataclass(frozen=True)
class RunOptions:
    """How to localize: the filter, the index, the execution strategy and the start; optionally a
    kidnapping at iteration ``kidnap_at`` to ``kidnap_to`` (a KIDNAP_TARGETS name) and failure recovery."""

    filter: FilterConfig = field(default_factory=FilterConfig)
    index: str = "grid"
    strategy: str = "serial"
    threads: int = 1
    global_start: bool = False
    iterations: int | None = None
    kidnap_at: int | None = None
    kidnap_to: str = "bedroom"
    recovery: RecoveryConfig | None = None


def episode_world(world: DemoWorld, options: RunOptions) -> DemoWorld:
    """The world the run sees: ``world`` itself, or with the kidnapping the options ask for."""
    if options.kidnap_at is None:
        return world
    return kidnapped_world(world, options.kidnap_at, options.kidnap_to)


def odometry_ate(world: DemoWorld, n: int | None = None) -> float:
    """RMS position error of odometry alone over the first n frames: the drift the filter must remove."""
    d = world.odometry[:n, :2] - world.localization.poses[:n, :2]
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))


def localize_route(
    world: DemoWorld, options: RunOptions, on_record: Callable[[Record, Step], Any] | None = None
) -> tuple[list[Record], dict[str, Any]]:
    """Run the filter along ``world.localization`` (kidnapped if the options say so); returns the records
    and a summary."""
    cfg = options.filter
    world = episode_world(world, options)
    index = build_index(options.index, world.point_map, cfg.sensor.radius)
    steps = islice(simulated_steps(world.camera, world.localization, world.odometry, cfg.points, cfg.seed),
                   options.iterations)
    free_space = FreeSpace.from_map(world.point_map) if options.global_start or options.recovery else None
    recovery = None
    with make_executor(options.strategy, options.threads) as executor:
        mcl = MonteCarloLocalizer(index, world.camera.T_base_camera, cfg, executor)
        if options.global_start:
            assert free_space is not None
            mcl.init_global(free_space)
        else:
            mcl.init_tracking(world.localization.T_world_base[0])
        if options.recovery is not None:
            assert free_space is not None
            recovery = mcl.after_step = AugmentedRecovery(free_space, options.recovery)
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
    if options.kidnap_at is not None:
        errors = [r.position_error_m for r in records]
        summary.update(kidnap_at=options.kidnap_at, kidnap_to=options.kidnap_to,
                       recovered_after_iterations=recovered_after(errors, options.kidnap_at, RECOVERY_ERROR_M,
                                                                  RECOVERY_HOLD))
    if recovery is not None:
        summary.update(recovery.summary(options.kidnap_at))
        spread = [e.particles for e in recovery.events if e.kind == "reinit"]
        summary["max_particles"] = max([cfg.particles, *spread])
    return records, summary
