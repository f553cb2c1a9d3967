"""A likelihood annealed after a global spread, so that no look-alike place wins on a lucky draw.

Particles spread over a whole map land near the true pose only roughly. The tracking likelihood is
sharp (a frame's points count as ``SensorModel.effective_points`` independent ones, 17), so the first
corrections weigh the places by how close their luckiest particle fell to its peak, not by how well the
place fits: a place 60 cm to the side that happened to be hit closer can take all the weight in two or
three resamplings, and the true place, which fits every frame better once found, has no particle left
to be found with (the simulated apartment's global runs, before this: about one in twenty). Annealing
(Deutscher, Blake and Reid 2000, the annealed particle filter; Neal 2001, annealed importance sampling)
corrects with a flatter likelihood first and sharpens it by a fixed factor per correction: the
resampling's jitter lets every candidate place climb to its own peak while none is dropped yet, and by
the time the likelihood is the tracking one the places compete on their peaks. The set stays wider
meanwhile, so KLD sampling keeps more particles for longer.

The paper's rank-based resampling keeps the same particles under any tempering; annealing changes what
systematic resampling keeps, and the weights the estimate and its covariance come from.
"""

from __future__ import annotations

from dataclasses import dataclass

from rgbd_mcl._validate import check_field_types, check_range


@dataclass(frozen=True)
class Annealing:
    """The effective points of the first correction after a global spread, and their growth per
    correction until they reach the sensor model's own."""

    #: Effective points of the first correction (0.01 or more: fewer mean no likelihood at all).
    start: float = 1.0
    growth: float = 1.3

    def __post_init__(self) -> None:
        check_field_types(self, "annealing")
        check_range("annealing.start", self.start, 0.01, 1e6)
        check_range("annealing.growth", self.growth, 1.0, 100.0, open_low=True)

    def factor(self, correction: int, effective_points: float) -> float:
        """The multiplier, at most 1, of correction ``correction`` (0: the first after the spread) on
        log-weights tempered for ``effective_points``."""
        return min(1.0, self.start * self.growth**correction / effective_points)
