"""The streaming localizer: the one object every frame source (simulator, TUM folder, ROS bag, live
camera) feeds, frame by frame.

>>> loc = Localizer(read_map("map.ply"), intrinsics, T_base_camera)      # doctest: +SKIP
>>> loc.initialize(T_map_base)                                           # doctest: +SKIP
>>> for stamp, T_odom_base, depth, rgb in frames:                        # doctest: +SKIP
...     pose = loc.update(stamp, T_odom_base, depth, rgb)

Each update turns the odometry pose into the increment since the previous frame (REP-105: odometry is
T_odom_base, drifting but smooth), samples Z' from the frame with a random stream keyed by (seed,
frame), and runs one filter iteration. With a DeadlineController the points per frame adapt to a rate.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from rgbd_mcl._limits import DEPTH_SCALE_RANGE, is_depth_scale
from rgbd_mcl._types import F32, F64, U8
from rgbd_mcl.camera import Intrinsics
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.disk_cache import index_cached
from rgbd_mcl.map.free_space import FreeSpace
from rgbd_mcl.map.index import NeighbourIndex
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.deadline import DeadlineController
from rgbd_mcl.mcl.estimation import normalised_weights
from rgbd_mcl.mcl.executor import Executor, SerialExecutor
from rgbd_mcl.mcl.filter import PHASES, FilterConfig, ParticleFilter
from rgbd_mcl.mcl.motion import odometry_increment
from rgbd_mcl.mcl.observation import Observation, sample_observation
from rgbd_mcl.mcl.recovery import AugmentedRecovery, RecoveryConfig
from rgbd_mcl.mcl.state import (
    covariance_6x6,
    matrices_from_states,
    matrix_from_state,
    state_sigma_from_covariance,
)

#: Random stream of the pixels sampled from each frame (keyed by seed and frame index).
_OBSERVATION_STREAM = 0x0B5


class PoseEstimate(NamedTuple):
    """What one update produced. ``T_map_base`` (4, 4); ``covariance`` (6, 6), the particle set's times the
    config's ``covariance_scale``, over x, y, z, roll, pitch, yaw (m², rad²; zero rows for what a planar
    state holds fixed; a 6-DOF state's rotation block is over the rotation vector in the estimate's own
    frame, the local tangent, which agrees with roll, pitch and yaw for small spreads about a level base); ``state`` the filter's rows (x, y, yaw or x, y, z, qx, qy,
    qz, qw); ``points`` the observed points that weighed the particles (0: the frame only predicted);
    ``timings_ms`` per phase (and "sample": drawing Z' from a whole frame); ``ess`` the effective sample
    size of the weights the estimate was taken from (before resampling); ``widened`` whether the camera disagreed with the odometry and the frame's
    motion noise became the wide mixture (rgbd_mcl.mcl.adaptation)."""

    stamp: float
    T_map_base: F64
    covariance: F64
    particles: int
    points: int
    iteration: int
    cluster_weight: float
    state: F64
    timings_ms: dict[str, float]
    ess: float = float("nan")
    widened: bool = False


def default_min_points(points: int) -> int:
    """Valid points a frame needs to be weighed by, unless told: a tenth of the points per iteration."""
    return max(1, points // 10)


class Localizer:
    """Monte Carlo localization of base_link in a coloured point map from RGBD frames and odometry.

    ``point_map``: the map (a ColorPointMap, or a path read with rgbd_mcl.map.disk_cache.read_map_cached).
    ``intrinsics``: the depth camera's (registered colour); None when only ``update_observation`` is used.
    ``T_base_camera`` (4, 4): the camera's mount on the base (identity: the camera is the base).
    ``index``: a neighbour-index name (grid, octree, lookup, field) or a built NeighbourIndex; a named index
    of a map of a million points or more is kept on disk (rgbd_mcl.map.disk_cache) and mapped back next time.
    ``depth_scale``: raw depth units per metre for integer depth images (TUM 5000, millimetres 1000).
    Frames with fewer than ``min_points`` valid points (default a tenth of ``config.points``) only predict.
    """

    def __init__(
        self,
        point_map: ColorPointMap | str | os.PathLike[str],
        intrinsics: Intrinsics | None = None,
        T_base_camera: F64 | None = None,
        config: FilterConfig | None = None,
        *,
        index: str | NeighbourIndex = "grid",
        executor: Executor | None = None,
        recovery: RecoveryConfig | None = None,
        deadline: DeadlineController | None = None,
        depth_scale: float = 1.0,
        max_depth: float | None = None,
        min_points: int | None = None,
        oversample: float = 4.0,
    ) -> None:
        if not isinstance(point_map, ColorPointMap):
            from rgbd_mcl.map.disk_cache import read_map_cached

            point_map = read_map_cached(point_map)
        self.point_map = point_map
        config = config or FilterConfig()
        #: The configuration it was built with (``config`` is the one in force now).
        self.base_config = config
        self.intrinsics = intrinsics
        T = np.eye(4) if T_base_camera is None else np.asarray(T_base_camera, np.float64)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ConfigError(f"T_base_camera: expected a finite (4, 4) transform, got shape {T.shape}")
        if not is_depth_scale(depth_scale):
            raise ConfigError(f"depth_scale: expected {DEPTH_SCALE_RANGE}, got {depth_scale}")
        self.index = index if isinstance(index, NeighbourIndex) else index_cached(
            index, point_map, config.sensor.radius)
        self.filter = ParticleFilter(self.index, T, config, executor or SerialExecutor())
        self.deadline = deadline
        self.depth_scale = float(depth_scale)
        self.max_depth = max_depth
        self.oversample = oversample
        self.min_points = default_min_points(config.points) if min_points is None else int(min_points)
        self._free_space: FreeSpace | None = None
        self.recovery: AugmentedRecovery | None = None
        if recovery is not None:
            self.recovery = self.filter.after_step = AugmentedRecovery(self.free_space, recovery)
        self._T_odom_previous: F64 | None = None
        self._apply_deadline()

    @property
    def config(self) -> FilterConfig:
        """The filter's configuration now (a deadline or a recovery may have changed points or particles)."""
        return self.filter.config

    @property
    def T_base_camera(self) -> F64:
        return self.filter.T_base_camera

    @property
    def free_space(self) -> FreeSpace:
        """The map's free floor (computed once, on first use): where global draws put particles."""
        if self._free_space is None:
            self._free_space = FreeSpace.from_map(self.point_map)
        return self._free_space

    @property
    def frames(self) -> int:
        """Frames seen so far (the index of the next one): the filter's iteration count."""
        return self.filter.iteration

    # -- initial distributions ---------------------------------------------------------------------
    def initialize(self, T_map_base: F64, covariance: F64 | None = None, *, sigma: F64 | None = None) -> None:
        """Track from a known pose T_map_base (4, 4), spread by a 6x6 ``covariance`` (x, y, z, roll,
        pitch, yaw: for the 6-DOF state a rotation vector in the base frame, which they are for small
        angles about a level base) or per-tangent-row ``sigma`` (3 or 6 values); neither: the filter's
        default (5 cm, 3 degrees)."""
        T = np.asarray(T_map_base, np.float64)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ConfigError(f"initial pose: expected a finite (4, 4) transform, got shape {T.shape}")
        if covariance is not None:
            sigma = state_sigma_from_covariance(covariance, self.config.dim)
        if sigma is not None:
            sigma = np.asarray(sigma, np.float64)
            if sigma.shape != (self.config.dim,) or not np.all(np.isfinite(sigma) & (sigma >= 0)):
                raise ConfigError(f"init_sigma: expected {self.config.dim} finite values >= 0 for the "
                                  f"{self.config.state} state, got {sigma.size}")
        self.filter.init_tracking(T, sigma)
        self._T_odom_previous = None

    def initialize_global(self) -> None:
        """Particles uniform over the map's free floor and over yaw (global localization): the configured
        count, or KLD sampling's maximum with ``config.adaptive``. A 6-DOF state is a ground robot's, its
        base level on the floor (ParticleFilter.init_global)."""
        self.filter.init_global(self.free_space)
        self._T_odom_previous = None

    # -- frames --------------------------------------------------------------------------------------
    def update(self, stamp: float, T_odom_base: F64, depth: F32 | F64 | np.ndarray, rgb: U8,
               resample: bool = True) -> PoseEstimate:
        """One frame: depth (h, w) in metres (float) or raw units (integer, divided by ``depth_scale``),
        rgb (h, w, 3) uint8 registered to it, T_odom_base (4, 4) the odometry pose at ``stamp``;
        ``resample`` false keeps the weights for the next correction (ParticleFilter.step)."""
        if self.intrinsics is None:
            raise ConfigError("update: this Localizer has no intrinsics; give them, or use update_observation")
        t0 = time.perf_counter()
        raw = np.asarray(depth)
        metres: F32 | F64 = raw if np.issubdtype(raw.dtype, np.floating) else (
            raw.astype(np.float32) / np.float32(self.depth_scale))
        # keyed by the frame's index (the filter's iteration): the same pixels whatever the executor
        rng = np.random.default_rng([self.config.seed, self.filter.iteration, _OBSERVATION_STREAM])
        obs = sample_observation(
            metres, rgb, self.intrinsics, self.config.points, rng, oversample=self.oversample,
            max_depth=self.max_depth)
        sample_ms = (time.perf_counter() - t0) * 1e3
        enough = len(obs) >= min(self.min_points, self.config.points)  # else too few to weigh by: predict only
        pose = self.update_observation(stamp, T_odom_base, obs if enough else None, resample)
        pose.timings_ms["sample"] = sample_ms  # the frame's own stage, before the filter's phases
        return pose

    def update_observation(self, stamp: float, T_odom_base: F64, observation: Observation | None,
                           resample: bool = True) -> PoseEstimate:
        """One frame given as its sampled points (camera frame) with colours, or None: predict only."""
        T_odom_base = np.asarray(T_odom_base, np.float64)
        prev = self._T_odom_previous
        T_u = np.eye(4) if prev is None else odometry_increment(prev, T_odom_base)
        self._T_odom_previous = T_odom_base
        est = self.filter.step(T_u, observation, resample)
        points = 0 if observation is None else min(len(observation), self.config.points)
        timings = dict(self.filter.timings_ms)
        if self.deadline is not None:
            self.deadline.update(sum(timings[p] for p in PHASES), points, self.config.particles)
            self._apply_deadline()  # for the next frame, outside this one's timing
        covariance = covariance_6x6(est.covariance * self.config.covariance_scale)
        return PoseEstimate(float(stamp), matrix_from_state(est.state), covariance,
                            self.filter.states.shape[1], points, self.filter.iteration - 1,
                            est.cluster_weight, est.state, timings, self.filter.ess, self.filter.widened)

    def _apply_deadline(self) -> None:
        if self.deadline is None:
            return
        n = self.deadline.next_points(self.config.particles)
        if n != self.config.points:
            self.filter.config = replace(self.filter.config, points=n)

    # -- viewers -------------------------------------------------------------------------------------
    def particles(self) -> tuple[F64, F64]:
        """The particle set as poses T_map_base (N, 4, 4) and normalised weights (N,)."""
        return matrices_from_states(self.filter.states), normalised_weights(self.filter.log_weights)
