"""Motion noise that follows how far the odometry deserves belief.

Wheel odometry is good until it is not: a wheel spins on a threshold, skids on a fast turn, the robot is
bumped. Fixed motion noise must then choose between trusting slipping odometry as if it were exact (the
particles are carried away faster than the camera can pull them back, and once they are beyond the
likelihood's radius nothing pulls at all) and blurring every clean frame.

So the filter asks, frame by frame, whether the camera disagrees with where the odometry put the
particles: the fit of the best particles (estimation.point_likelihood, per point and above the outlier
floor, so it means the same for any |Z'|) well below its running level. When it does, the motion model
of that frame becomes a mixture: ordinary noise, and ``inflation`` times wider along the travel (the
forward translation and the yaw, where slipping and skidding wheels err; rgbd_mcl.mcl.motion). The
frame is predicted once more from the same particles with the wider noise and corrected on the same
points; if the frame still disagrees, once more with the noise that much wider sideways, where a push or
a bump carries a robot whose wheels felt nothing, a part kept only where its best particles fit better
than the rest's (facing a blank wall, a sideways shift changes nothing the camera sees, and the part would
only spread the set along the wall). Slip, the common cause, is tried first. The sets together, a
sample of the mixture, go to the resampling, which draws the usual count from them by weight: where a
wide part fits better it takes over, where none does the ordinary part keeps the frame as it was. This
is a heavy-tailed motion model whose tail is switched on by the camera; a frame costs a second (at most
a third) prediction and correction only when it disagrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rgbd_mcl._validate import check_field_types, check_range


@dataclass(frozen=True)
class MotionAdaptation:
    """When a frame's motion noise becomes the wide mixture, and how wide."""

    #: A frame disagrees when the best particles' fit falls below this share of its running level.
    threshold: float = 0.8
    #: The wide parts' motion noise along the travel or sideways, as a multiple of the configured noise.
    inflation: float = 8.0
    #: Weight of each frame in the fit's running level (an exponential average).
    alpha: float = 0.1
    #: The fit averages the per-point likelihood over the best particles, this share of the set.
    top_fraction: float = 0.25
    #: Try the sideways part where widening along the travel does not explain a frame (false: along the
    #: travel only).
    sideways: bool = True

    def __post_init__(self) -> None:
        check_field_types(self, "motion_adaptation")
        check_range("motion_adaptation.threshold", self.threshold, 0.0, 1.0)
        check_range("motion_adaptation.inflation", self.inflation, 1.0, 100.0, open_low=True)
        check_range("motion_adaptation.alpha", self.alpha, 0.0, 1.0, open_low=True)
        check_range("motion_adaptation.top_fraction", self.top_fraction, 0.0, 1.0, open_low=True)


@dataclass
class AdaptationState:
    """One run's side of the adaptation: the fit's running level and the frames that disagreed."""

    config: MotionAdaptation
    level: float = math.nan
    #: Frames whose motion noise became the wide mixture ...
    widened: int = 0
    #: ... and those of them whose mixture kept a sideways part.
    sideways: int = 0

    def disagrees(self, fit: float) -> bool:
        """Whether a frame's fit is poor enough, against the running level, to widen its motion noise."""
        return math.isfinite(self.level) and fit < self.config.threshold * self.level

    def settle(self, fit: float, disagreed: bool) -> None:
        """A frame's final fit joins the running level, ten times more slowly after a disagreement, so
        that a long slip does not become the new normal."""
        if not math.isfinite(self.level):
            self.level = fit
            return
        alpha = self.config.alpha / 10.0 if disagreed else self.config.alpha
        self.level += alpha * (fit - self.level)

    def reset(self) -> None:
        """A new initial distribution: its first fits say nothing of the odometry."""
        self.level = math.nan
