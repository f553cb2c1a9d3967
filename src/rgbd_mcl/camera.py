"""Pinhole camera intrinsics and back-projection of depth pixels to optical-frame points."""

from __future__ import annotations

import math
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


#: Fields of view (degrees, along each image axis) a pinhole depth camera has: 1e300 px focal lengths
#: ran to metres of error, and 1e-300 px put every point at infinity (an internal error in calibrate).
FIELD_OF_VIEW_DEG = (1.0, 170.0)


def check_intrinsics(k: Intrinsics, what: str) -> Intrinsics:
    """``k``, or a DatasetError naming ``what``: finite focal lengths giving a field of view within
    FIELD_OF_VIEW_DEG, a positive image size, the principal point inside the image."""
    values = (k.fx, k.fy, k.cx, k.cy)
    if not all(math.isfinite(v) for v in values) or k.fx <= 0 or k.fy <= 0:
        raise DatasetError(f"{what}: expected finite, positive focal lengths, got fx={k.fx} fy={k.fy}")
    if k.width < 1 or k.height < 1:
        raise DatasetError(f"{what}: expected a positive image size, got {k.width}x{k.height}")
    lo, hi = FIELD_OF_VIEW_DEG
    for name, f, size in (("fx", k.fx, k.width), ("fy", k.fy, k.height)):
        fov = math.degrees(2.0 * math.atan(size / (2.0 * f)))
        if not lo <= fov <= hi:
            least, most = (size / (2.0 * math.tan(math.radians(v / 2.0))) for v in (hi, lo))
            raise DatasetError(f"{what}: {name} {f:g} px gives a {fov:.4g} deg field of view across {size} px; "
                               f"expected a depth camera's, {lo:g} to {hi:g} deg ({name} {math.ceil(least)} to "
                               f"{math.floor(most)} px)")
    if not (0 <= k.cx <= k.width and 0 <= k.cy <= k.height):
        raise DatasetError(
            f"{what}: principal point ({k.cx}, {k.cy}) lies outside the {k.width}x{k.height} image"
        )
    return k


#: The Asus Xtion / Kinect-like camera of the paper and the simulated apartment.
XTION = Intrinsics(fx=570.3, fy=570.3, cx=319.5, cy=239.5, width=640, height=480)


#: Median valid depths outside this range (metres) suggest a wrong depth scale: no depth camera's frame
#: lies mostly nearer or farther.
PLAUSIBLE_MEDIAN_DEPTH = (0.1, 20.0)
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
