"""What one frame tells the filter: a random subset Z' of its valid pixels as camera-frame points with
HSV colours (the paper samples 100-500 of a 640x480 frame's ~300,000 points)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rgbd_mcl._types import F32, F64, U8
from rgbd_mcl.camera import Intrinsics, backproject
from rgbd_mcl.color import hsv_from_rgb
from rgbd_mcl.errors import ConfigError


@dataclass(frozen=True)
class Observation:
    """The subset Z' of one frame: points (m, 3) float32 in the camera optical frame, hsv (m, 3)."""

    points: F32
    hsv: F32

    def __post_init__(self) -> None:
        object.__setattr__(self, "points", np.ascontiguousarray(self.points, np.float32))
        object.__setattr__(self, "hsv", np.ascontiguousarray(self.hsv, np.float32))
        if self.points.ndim != 2 or self.points.shape[1] != 3 or self.hsv.shape != self.points.shape:
            raise ConfigError(f"observation: expected points and hsv of shape (m, 3), got "
                              f"{self.points.shape} and {self.hsv.shape}")

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def subset(self, n: int, rng: np.random.Generator) -> Observation:
        """A random subset of at most n points, without replacement."""
        if len(self) <= n:
            return self
        pick = np.sort(rng.choice(len(self), size=n, replace=False))
        return Observation(self.points.take(pick, axis=0), self.hsv.take(pick, axis=0))  # take: 2-4x a fancy index



def sample_observation(
    depth: F32 | F64,
    rgb: U8,
    intrinsics: Intrinsics,
    n: int,
    rng: np.random.Generator,
    *,
    oversample: float = 4.0,
    max_depth: float | None = None,
) -> Observation:
    """Up to ``n`` random valid pixels of a registered frame, depth (h, w) metres (0 or non-finite: no
    reading) and rgb (h, w, 3), as camera-frame points (m, 3) with HSV colours.

    Only ``oversample * n`` random pixels are looked at, not the whole image; when too few of them are
    valid (a mostly empty depth image) every valid pixel is considered instead.
    """
    intrinsics.check_image(depth.shape, "depth")
    intrinsics.check_image(rgb.shape, "rgb")
    size = depth.size
    far = math.inf if max_depth is None else max_depth
    flat = depth.reshape(-1)
    cand = rng.choice(size, size=min(size, math.ceil(oversample * n)), replace=False)
    z = flat[cand]
    pick = cand[np.isfinite(z) & (z > 0) & (z <= far)]
    if len(pick) < n and len(cand) < size:
        valid = np.flatnonzero(np.isfinite(flat) & (flat > 0) & (flat <= far))
        pick = valid if len(valid) <= n else rng.choice(valid, size=n, replace=False)
    pick = pick[:n]
    v, u = np.divmod(pick, intrinsics.width)
    points = backproject(u, v, flat[pick], intrinsics)
    return Observation(points, hsv_from_rgb(rgb[v, u]))
