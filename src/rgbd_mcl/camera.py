"""Pinhole camera intrinsics and back-projection of depth pixels to optical-frame points."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rgbd_mcl._types import F32, F64, I64, U8
from rgbd_mcl.errors import DatasetError


class RGBDFrame(NamedTuple):
    """One registered RGBD frame: depth (h, w) float32 metres (0 = no reading), rgb (h, w, 3) uint8."""

    timestamp: float
    depth: F32
    rgb: U8


class Intrinsics(NamedTuple):
    """Pinhole intrinsics in pixels; images are ``height`` rows by ``width`` columns."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def check_image(self, shape: tuple[int, ...], what: str) -> None:
        """Raise a DatasetError naming ``what`` if an image's size does not match these intrinsics."""
        if tuple(shape[:2]) != (self.height, self.width):
            raise DatasetError(
                f"{what}: image is {shape[1]}x{shape[0]} but the intrinsics expect {self.width}x{self.height}"
            )


#: The Asus Xtion / Kinect-like camera of the paper and the simulated apartment.
XTION = Intrinsics(fx=570.3, fy=570.3, cx=319.5, cy=239.5, width=640, height=480)


#: Kinect-style depth noise sigma(z) = base + quadratic (z - z0)^2, metres (the simulator's truth and the
#: sensor model's default belief).
KINECT_SIGMA_BASE, KINECT_SIGMA_QUADRATIC, KINECT_SIGMA_Z0 = 0.0012, 0.0019, 0.4


def depth_noise_sigma(
    z: F32 | F64 | float, base: float = KINECT_SIGMA_BASE, quadratic: float = KINECT_SIGMA_QUADRATIC,
    z0: float = KINECT_SIGMA_Z0,
) -> F64:
    """Depth noise standard deviation (metres) at depth ``z`` (metres)."""
    return np.asarray(base + quadratic * (np.asarray(z, np.float64) - z0) ** 2)


def backproject(u: I64 | F64, v: I64 | F64, depth: F32 | F64, intrinsics: Intrinsics) -> F32:
    """Optical-frame points (m, 3) float32 from pixel columns ``u``, rows ``v`` and depths in metres."""
    z = np.asarray(depth, np.float64)
    x = (np.asarray(u, np.float64) - intrinsics.cx) * z / intrinsics.fx
    y = (np.asarray(v, np.float64) - intrinsics.cy) * z / intrinsics.fy
    return np.stack([x, y, z], axis=-1).astype(np.float32)


def backproject_image(depth: F32, intrinsics: Intrinsics, stride: int = 1) -> tuple[F32, I64, I64]:
    """Points (m, 3) of every ``stride``-th valid pixel (depth > 0 and finite), with their rows and columns."""
    intrinsics.check_image(depth.shape, "depth")
    sub = depth[::stride, ::stride]
    v, u = np.nonzero(np.isfinite(sub) & (sub > 0))
    v, u = v * stride, u * stride
    return backproject(u, v, depth[v, u], intrinsics), v, u
