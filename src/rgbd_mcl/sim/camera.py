"""A simulated Asus Xtion / Kinect-style RGBD camera on a wheeled base.

The camera ray-casts the scene (rgbd_mcl.sim._render_kernels) and then applies the sensor model:

* depth is the optical-frame z, valid in [min_range, max_range] (0 = no reading, as the sensor reports);
* depth noise is Gaussian with sigma(z) = sigma0 + k (z - z0)^2 (Nguyen, Izadi and Lovell's Kinect fit);
* depth is quantised in disparity, d = f b / z rounded to ``disparity_step`` pixels, so steps grow as z^2;
* readings are missing at grazing incidence, on both sides of depth edges, beyond range and at random;
* colour gets Gaussian noise per channel.

Randomness comes only from the numpy Generator passed in. ``render_pixels`` casts only the pixels asked
for (plus their 4 neighbours for the edge test), so a localizer can sample ~1000 pixels a frame cheaply;
with the noise off it returns exactly those pixels of ``render``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from rgbd_mcl._types import F32, F64, I32, I64, U8
from rgbd_mcl.camera import (
    KINECT_SIGMA_BASE,
    KINECT_SIGMA_QUADRATIC,
    KINECT_SIGMA_Z0,
    XTION,
    Intrinsics,
    RGBDFrame,
    backproject,
    depth_noise_sigma,
)
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import camera_mount, matrix_from_planar
from rgbd_mcl.sim import _render_kernels as K
from rgbd_mcl.sim.scene import Scene

#: Default mount: a Kobuki/TurtleBot-like base with the camera 0.6 m up, pitched 12 degrees down, so the
#: floor is seen from about 0.9 m and walls and furniture up to about 1.2 m height at 3 m.
DEFAULT_HEIGHT = 0.6
DEFAULT_TILT_DEG = 12.0
#: Rays beyond this are not followed (the apartment's diagonal is about 13 m).
T_FAR = 15.0


@dataclass(frozen=True)
class CameraNoise:
    """Range limits and noise of the depth and colour channels. Lengths in metres, angles in degrees."""

    min_range: float = 0.5
    max_range: float = 4.5
    sigma0: float = KINECT_SIGMA_BASE
    sigma_k: float = KINECT_SIGMA_QUADRATIC
    sigma_z0: float = KINECT_SIGMA_Z0
    #: disparity quantisation in pixels (Kinect: 1/8) with the projector-camera baseline; 0 disables
    disparity_step: float = 0.125
    baseline: float = 0.075
    #: readings vanish when the ray meets the surface more obliquely than this (angle to the normal)
    max_incidence_deg: float = 80.0
    #: a pixel whose 4-neighbour's depth differs by more than this fraction of its own depth is missing
    edge_jump: float = 0.04
    #: probability that any other reading is missing
    dropout: float = 0.005
    #: colour noise, standard deviation in uint8 steps
    rgb_sigma: float = 3.0

    def depth_sigma(self, z: F64 | float) -> F64:
        """Depth noise standard deviation (metres) at depth z (metres)."""
        return depth_noise_sigma(z, self.sigma0, self.sigma_k, self.sigma_z0)

    def noiseless(self) -> CameraNoise:
        """The same sensor without its random parts (noise, dropout); range, grazing, edge and
        quantisation rules stay, since they are deterministic."""
        return replace(self, sigma0=0.0, sigma_k=0.0, dropout=0.0, rgb_sigma=0.0)


class Trace(NamedTuple):
    """Noise-free ray-cast results per pixel: depth z (m,) metres (inf: no surface), |cos| of the
    incidence angle, linear colour (m, 3) float in [0, 1] and surface index (-1: none)."""

    z: F64
    cos: F64
    rgb: F32
    surface: I32


def subsampled(intrinsics: Intrinsics, stride: int) -> Intrinsics:
    """Intrinsics of every ``stride``-th pixel, pixel (u, v) of the result being (stride u, stride v)."""
    if stride < 1 or intrinsics.width % stride or intrinsics.height % stride:
        raise ConfigError(
            f"stride: expected a divisor of {intrinsics.width}x{intrinsics.height}, got {stride}"
        )
    s = float(stride)
    return Intrinsics(
        intrinsics.fx / s,
        intrinsics.fy / s,
        intrinsics.cx / s,
        intrinsics.cy / s,
        intrinsics.width // stride,
        intrinsics.height // stride,
    )


def _as_matrix(T_world_base: F64) -> F64:
    T = np.asarray(T_world_base, float)
    if T.shape == (3,):
        return np.asarray(matrix_from_planar(*T), float)
    if T.shape != (4, 4):
        raise ConfigError(
            f"T_world_base: expected a (4, 4) transform or an (x, y, yaw) pose, got shape {T.shape}"
        )
    return T


class RGBDCamera:
    """An RGBD camera mounted on a base at ``T_base_camera`` (optical frame), looking into ``scene``.

    Poses passed in are T_world_base, (4, 4) or planar (x, y, yaw); the camera is at
    ``T_world_base @ T_base_camera``.
    """

    def __init__(
        self,
        scene: Scene,
        intrinsics: Intrinsics = XTION,
        T_base_camera: F64 | None = None,
        noise: CameraNoise | None = None,
    ) -> None:
        self.scene = scene
        self.intrinsics = intrinsics
        self.T_base_camera = (
            camera_mount(DEFAULT_HEIGHT, DEFAULT_TILT_DEG)
            if T_base_camera is None
            else np.asarray(T_base_camera, float)
        )
        self.noise = noise if noise is not None else CameraNoise()

    def T_world_camera(self, T_world_base: F64) -> F64:
        return _as_matrix(T_world_base) @ self.T_base_camera

    def trace(
        self,
        T_world_base: F64,
        u: F64 | I64,
        v: F64 | I64,
        intrinsics: Intrinsics | None = None,
        with_color: bool = True,
    ) -> Trace:
        """Noise-free ray cast of pixels (u columns, v rows) of ``intrinsics`` (default: the camera's)."""
        K_ = self.intrinsics if intrinsics is None else intrinsics
        T = self.T_world_camera(T_world_base)
        u = np.ascontiguousarray(u, np.float64).ravel()
        v = np.ascontiguousarray(v, np.float64).ravel()
        if u.shape != v.shape:
            raise ConfigError(f"pixels: expected u and v of one shape, got {u.shape} and {v.shape}")
        m = u.shape[0]
        z, cos = np.empty(m), np.empty(m)
        rgb = np.empty((m, 3) if with_color else (0, 3))
        surface = np.empty(m, np.int32)
        p = self.scene.packed
        K.cast_pixels(
            u,
            v,
            K_.fx,
            K_.fy,
            K_.cx,
            K_.cy,
            np.ascontiguousarray(T[:3, :3]),
            np.ascontiguousarray(T[:3, 3]),
            T_FAR,
            with_color,
            p.box_lo,
            p.box_hi,
            p.box_mat,
            p.cyl,
            p.cyl_mat,
            p.room_rect,
            p.room_mat,
            p.floor_mat,
            p.mat_a,
            p.mat_b,
            p.mat_pattern,
            p.mat_period,
            p.mat_seed,
            p.grid_origin,
            p.grid_cell,
            p.grid_nx,
            p.grid_ny,
            p.cell_start,
            p.cell_items,
            z,
            cos,
            rgb,
            surface,
        )
        return Trace(z, cos, rgb.astype(np.float32), surface)

    def _measure(
        self, z: F64, cos: F64, rgb: F32, edge: np.ndarray, rng: np.random.Generator, fx: float
    ) -> tuple[F32, U8]:
        """Turn noise-free traces into sensor readings; draws have fixed sizes, so a seed fixes a frame."""
        sm = self.noise
        finite = np.isfinite(z)
        zt = np.where(finite, z, 0.0)
        valid = finite & ~edge & (cos >= np.cos(np.deg2rad(sm.max_incidence_deg)))
        zm = zt + rng.standard_normal(z.shape) * sm.depth_sigma(zt) if sm.sigma0 or sm.sigma_k else zt
        if sm.disparity_step > 0:
            fb = fx * sm.baseline
            disparity = np.rint(fb / np.maximum(zm, 1e-3) / sm.disparity_step) * sm.disparity_step
            zm = fb / np.maximum(disparity, 1e-9)
        valid &= (zm >= sm.min_range) & (zm <= sm.max_range)
        if sm.dropout > 0:
            valid &= rng.random(z.shape) >= sm.dropout
        depth = np.where(valid, zm, 0.0).astype(np.float32)
        color = rgb.astype(np.float64) * 255.0
        if sm.rgb_sigma > 0:
            color += rng.standard_normal(color.shape) * sm.rgb_sigma
        return depth, np.clip(np.rint(color), 0, 255).astype(np.uint8)

    def frame_intrinsics(self, stride: int = 1) -> Intrinsics:
        """Intrinsics of frames rendered with ``stride``."""
        return subsampled(self.intrinsics, stride)

    def render(
        self, T_world_base: F64, rng: np.random.Generator, stride: int = 1, timestamp: float = 0.0
    ) -> RGBDFrame:
        """A full frame, or every ``stride``-th pixel of one (intrinsics: ``frame_intrinsics(stride)``).

        Returns depth (h, w) float32 metres (0 = missing) and rgb (h, w, 3) uint8."""
        Ks = self.frame_intrinsics(stride)
        v, u = np.mgrid[0 : Ks.height, 0 : Ks.width]
        tr = self.trace(T_world_base, u.ravel(), v.ravel(), Ks)
        z = tr.z.reshape(Ks.height, Ks.width)
        edge = np.zeros(z.shape, bool)
        with np.errstate(invalid="ignore"):
            thr = self.noise.edge_jump * z
            jump = np.abs(z[:, 1:] - z[:, :-1])
            edge[:, 1:] |= jump > thr[:, 1:]
            edge[:, :-1] |= jump > thr[:, :-1]
            jump = np.abs(z[1:] - z[:-1])
            edge[1:] |= jump > thr[1:]
            edge[:-1] |= jump > thr[:-1]
        depth, rgb = self._measure(tr.z, tr.cos, tr.rgb, edge.ravel(), rng, self.intrinsics.fx)
        return RGBDFrame(float(timestamp), depth.reshape(z.shape), rgb.reshape(z.shape + (3,)))

    def render_pixels(self, T_world_base: F64, u: I64, v: I64, rng: np.random.Generator) -> tuple[F32, U8]:
        """Depth (m,) float32 metres (0 = missing) and rgb (m, 3) uint8 at full-resolution pixels
        (u columns, v rows), without rendering the rest of the frame."""
        Ki = self.intrinsics
        u = np.asarray(u, np.int64).ravel()
        v = np.asarray(v, np.int64).ravel()
        if u.shape != v.shape or (
            u.size and (u.min() < 0 or v.min() < 0 or u.max() >= Ki.width or v.max() >= Ki.height)
        ):
            raise ConfigError(f"pixels: expected u in [0, {Ki.width}) and v in [0, {Ki.height}) of one shape")
        tr = self.trace(T_world_base, u, v)
        # neighbours for the depth-edge rule: only those inside the image, as render() does
        du = np.array([-1, 1, 0, 0])
        dv = np.array([0, 0, -1, 1])
        nu, nv = u[:, None] + du, v[:, None] + dv
        inside = (nu >= 0) & (nu < Ki.width) & (nv >= 0) & (nv < Ki.height)
        zn = np.full(nu.shape, np.nan)
        zn[inside] = self.trace(T_world_base, nu[inside], nv[inside], with_color=False).z
        with np.errstate(invalid="ignore"):
            edge = np.any(np.abs(zn - tr.z[:, None]) > self.noise.edge_jump * tr.z[:, None], axis=1)
        return self._measure(tr.z, tr.cos, tr.rgb, edge, rng, Ki.fx)

    def observe(self, T_world_base: F64, n_points: int, rng: np.random.Generator) -> tuple[F32, U8]:
        """Points (m, 3) float32 in the camera optical frame and their rgb (m, 3) uint8: the valid
        readings among ``n_points`` pixels drawn uniformly (with replacement) from the image."""
        u = rng.integers(0, self.intrinsics.width, n_points)
        v = rng.integers(0, self.intrinsics.height, n_points)
        depth, rgb = self.render_pixels(T_world_base, u, v, rng)
        ok = depth > 0
        return backproject(u[ok], v[ok], depth[ok], self.intrinsics), rgb[ok]


def observe(
    scene: Scene | RGBDCamera, T_world_base: F64, n_points: int, rng: np.random.Generator
) -> tuple[F32, U8]:
    """``RGBDCamera.observe`` with the default camera when given a scene."""
    camera = scene if isinstance(scene, RGBDCamera) else RGBDCamera(scene)
    return camera.observe(T_world_base, n_points, rng)
