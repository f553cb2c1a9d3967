"""Localize along a simulated route: the library call behind ``rgbd-mcl demo``.

The simulated world (map, camera, route, odometry) is one more frame source for the one loop
(rgbd_mcl.pipeline.run): its steps carry points rendered straight from the scene. With ``kidnap_at`` the
robot is carried to another room at that iteration (rgbd_mcl.sim.kidnap), and with ``recovery`` the
filter runs augmented MCL (rgbd_mcl.mcl.recovery) to find it again.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from itertools import islice
from typing import Any

from rgbd_mcl.datasets.base import Step
from rgbd_mcl.geometry import matrix_from_planar
from rgbd_mcl.mcl.recovery import recovered_after
from rgbd_mcl.parallel import make_executor
from rgbd_mcl.pipeline.config import LocalizerConfig, build_localizer
from rgbd_mcl.pipeline.run import Record, RunObserver, run
from rgbd_mcl.pipeline.summary import run_summary
from rgbd_mcl.sim.episode import simulated_steps
from rgbd_mcl.sim.kidnap import kidnapped_world
from rgbd_mcl.sim.world import DemoWorld


@dataclass(frozen=True)
class RunOptions:
    """How to localize along the route: the localizer's configuration and the start; optionally a
    kidnapping at iteration ``kidnap_at`` to ``kidnap_to`` (a KIDNAP_TARGETS name)."""

    config: LocalizerConfig = field(default_factory=LocalizerConfig)
    global_start: bool = False
    iterations: int | None = None
    kidnap_at: int | None = None
    kidnap_to: str = "bedroom"


def episode_world(world: DemoWorld, options: RunOptions) -> DemoWorld:
    """The world the run sees: ``world`` itself, or with the kidnapping the options ask for."""
    if options.kidnap_at is None:
        return world
    return kidnapped_world(world, options.kidnap_at, options.kidnap_to)


def localize_route(
    world: DemoWorld, options: RunOptions, on_record: Callable[[Record, Step], Any] | None = None,
    observers: Sequence[RunObserver] = (),
) -> tuple[list[Record], dict[str, Any]]:
    """Run the filter along ``world.localization`` (kidnapped if the options say so); returns the records
    and the run's summary (rgbd_mcl.pipeline.summary)."""
    cfg = options.config.filter
    world = episode_world(world, options)
    route = world.localization
    steps = islice(simulated_steps(world.camera, route, world.odometry, cfg.points, cfg.seed), options.iterations)
    with make_executor(options.config.strategy, options.config.threads) as executor:
        t0 = time.perf_counter()
        localizer = build_localizer(options.config, world.point_map, world.camera.intrinsics,
                                    world.camera.T_base_camera, executor)
        index_s = time.perf_counter() - t0
        if options.global_start:
            localizer.initialize_global()
        else:
            localizer.initialize(route.T_world_base[0])
        t0 = time.perf_counter()
        records = run(localizer, steps, on_record, observers)
        wall_s = time.perf_counter() - t0
    T_odom = matrix_from_planar(world.odometry[:, 0], world.odometry[:, 1], world.odometry[:, 2])
    summary = run_summary(records, localizer, config=options.config, source=f"sim:{route.name}", frames=len(route),
                          mode="global" if options.global_start else "tracking", T_odom=T_odom,
                          groundtruth=route.T_world_base, index_build_s=index_s, wall_s=wall_s)
    if options.kidnap_at is not None:
        errors = [r.position_error_m for r in records]
        summary["kidnap"] = {
            "at_iteration": options.kidnap_at, "to": options.kidnap_to,
            "recovered_after_iterations": recovered_after(errors, options.kidnap_at)}
    if localizer.recovery is not None:
        summary["recovery"] = localizer.recovery.summary(options.kidnap_at)
        spread = [e.particles for e in localizer.recovery.events if e.kind == "reinit"]
        summary["recovery"]["max_particles"] = max([cfg.particles, *spread])
    return records, summary
