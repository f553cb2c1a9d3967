"""Real-time mode: choose |Z'| (points per iteration) so that each iteration meets a deadline 1/rate.

The correction dominates an iteration and costs about the same per particle-point pair, so the controller
keeps one figure, the iteration time per pair (ns), smoothed over iterations, and picks the most points
whose predicted time fits ``headroom`` of the deadline. Folding the fixed per-iteration cost (prediction,
resampling, Python) into that figure over-predicts at few points, but at the operating point the estimate
is exact (predicted = measured), so the loop settles where the measured time meets the target; it moves
there geometrically, by a factor fixed cost / target per step.

Only the point count is adapted. Fewer particles would also cut the time, but in tracking the particle
set's spread is what absorbs odometry error, and the filter's state arrays are sized once per run.
"""

from __future__ import annotations

import math

import numpy as np

from rgbd_mcl.errors import ConfigError


class DeadlineController:
    """Points per iteration for a target rate, from a smoothed cost per particle-point pair.

    ``headroom`` is the share of the deadline aimed at (iteration times scatter; the rest absorbs it).
    The estimate follows a slower iteration with weight ``rise`` and a faster one with weight ``fall``:
    quick to back off after a miss, slow to trust one lucky iteration. The first ``settle`` iterations
    take the measured cost as it is, so the controller reaches its operating point in a few iterations
    instead of creeping up from the first one, whose cost per pair the fixed cost inflates.
    """

    def __init__(
        self, rate_hz: float, min_points: int = 50, max_points: int = 500, *, headroom: float = 0.8,
        rise: float = 0.5, fall: float = 0.15, settle: int = 5, initial_points: int | None = None,
    ) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ConfigError(f"rate: expected a positive rate in Hz, got {rate_hz}")
        if not 1 <= min_points <= max_points:
            raise ConfigError(f"points: expected 1 <= min_points <= max_points, got {min_points}, {max_points}")
        if not 0.0 < headroom <= 1.0:
            raise ConfigError(f"headroom: expected a share of the deadline in (0, 1], got {headroom}")
        if not (0.0 < rise <= 1.0 and 0.0 < fall <= 1.0):
            raise ConfigError(f"smoothing: expected weights in (0, 1], got rise={rise}, fall={fall}")
        if settle < 0:
            raise ConfigError(f"settle: expected a number of iterations >= 0, got {settle}")
        self.rate_hz = float(rate_hz)
        self.min_points, self.max_points = int(min_points), int(max_points)
        self.headroom, self.rise, self.fall, self.settle = headroom, rise, fall, settle
        # Start low: the first iteration measures the cost before the controller spends the budget.
        start = min_points if initial_points is None else initial_points
        self.initial_points = int(np.clip(start, min_points, max_points))
        self.ns_per_pair: float | None = None
        self.iterations = 0
        self.misses = 0

    @property
    def deadline_ms(self) -> float:
        return 1000.0 / self.rate_hz

    @property
    def miss_rate(self) -> float:
        return self.misses / self.iterations if self.iterations else 0.0

    def next_points(self, particles: int) -> int:
        """|Z'| for the next iteration with ``particles`` particles, within [min_points, max_points]."""
        if self.ns_per_pair is None:
            return self.initial_points
        budget_ns = self.headroom * self.deadline_ms * 1e6
        n = math.floor(budget_ns / (self.ns_per_pair * max(particles, 1)))
        return int(min(max(n, self.min_points), self.max_points))

    def update(self, iteration_ms: float, points: int, particles: int) -> bool:
        """Account for an iteration that took ``iteration_ms`` with ``points`` x ``particles`` pairs;
        returns whether it missed the deadline."""
        missed = iteration_ms > self.deadline_ms
        self.iterations += 1
        self.misses += int(missed)
        if points > 0 and particles > 0 and iteration_ms > 0:
            sample = iteration_ms * 1e6 / (points * particles)
            if self.ns_per_pair is None or self.iterations <= self.settle:
                self.ns_per_pair = sample
            else:
                weight = self.rise if sample > self.ns_per_pair else self.fall
                self.ns_per_pair += weight * (sample - self.ns_per_pair)
        return missed
