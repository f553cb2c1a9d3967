"""The fixed workload of a timing study: the same pre-rendered steps in a loop, restarting at the route's
start, so every cell of a study times the same work."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.evaluation import timing_stats
from rgbd_mcl.mcl.motion import odometry_increment


class Workload:
    """Cycles through the steps; at the end of the route the filter starts again at its start pose."""

    def __init__(self, steps: Sequence[Step]) -> None:
        self.steps = list(steps)
        self.increments = [np.eye(4)] + [odometry_increment(a.T_odom_base, b.T_odom_base)
                                         for a, b in zip(self.steps[:-1], self.steps[1:])]

    def __call__(self, i: int) -> tuple[bool, F64, Any]:
        """(restart here?, odometry increment, observation) of iteration ``i`` (negative: warm-up)."""
        j = i % len(self.steps)
        return j == 0, self.increments[j], self.steps[j].sensor


def time_stats(samples_ms: F64) -> dict[str, float]:
    """mean_ms, median_ms, p95_ms of a cell's iteration times (rgbd_mcl.evaluation.timing_stats)."""
    t = timing_stats(samples_ms)
    return {"mean_ms": t.mean, "median_ms": t.median, "p95_ms": t.p95}
