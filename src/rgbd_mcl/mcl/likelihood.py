"""RGBD likelihood p(z | s): distance and colour of each observed point to its map neighbours.

For particle s and observed point z (camera frame, with its HSV colour), the point is moved to the map,
l = T_world_base(s) T_base_camera z (the paper's eq. (9)), and compared with the neighbours
MS = find(M, l, R, k). Its score is the best match over MS of

    exp(-d^2 / (2 sigma(z)^2) - c^2 / (2 sigma_c^2)),

d the distance, c the hue-aware colour distance (rgbd_mcl.color.color_distance), and sigma(z) the
Kinect-style depth noise at that range combined with the map's own resolution. The paper leaves the
score's form open; taking the best neighbour rather than a sum keeps it independent of map density.
A point is ``outlier + (1 - outlier) * score``, so an object missing from the map cannot zero a particle.

Two ways to combine the points into a particle weight:
``product`` (default): log w = sum_j log p_j, the independent-beam model of Probabilistic Robotics;
``sum``: the paper's eq. (7), w = mean_j p_j, which counts inliers and is blunter.
Product weights are tempered by ``effective_points / |Z'|``: the points of one frame, and consecutive
frames, share their surfaces and the map's errors, so together they know as much as a few dozen
independent points, not hundreds.

The defaults are ``rgbd-mcl calibrate`` on the real recording in the tests (SUN3D study room, an ASUS
Xtion, a 2 cm map; rgbd_mcl.pipeline.calibration): range noise fitted to the points' distances to the map
at the reference poses, colour noise and tempering chosen by the score of the reference under the
filter's runs; the floor ``outlier`` is chosen, not fitted (see there). A user's own camera
and map: run ``rgbd-mcl calibrate`` on a recording with ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np

from rgbd_mcl._types import F32, F64
from rgbd_mcl._validate import check_field_types, check_range
from rgbd_mcl.camera import KINECT_SIGMA_BASE, depth_noise_sigma
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.index import NeighbourIndex
from rgbd_mcl.map.kernels import FieldArrays
from rgbd_mcl.mcl import _likelihood_kernels as lk
from rgbd_mcl.mcl._field_scoring import STAMP as FIELD_SCORING_STAMP
from rgbd_mcl.mcl._field_scoring import ScoredField, score_table
from rgbd_mcl.mcl.executor import CHUNK, KernelCall
from rgbd_mcl.mcl.observation import Observation

WEIGHTINGS = ("product", "sum")
#: Largest neighbour-search radius, metres: beyond it every point of a room is a "neighbour".
MAX_RADIUS = 5.0
#: Smallest neighbour-search radius, metres: finer than any depth camera resolves (at 1e-300 m the
#: grid's cell count overflowed into an internal error).
MIN_RADIUS = 0.001
#: Largest distance noise (m; per m^2 for depth_sigma_quadratic): a metre of noise is no measurement.
MAX_SIGMA_M = 1.0
#: Smallest map and colour noise: the likelihood divides by their squares, and 1e-300 squared is 0 (an
#: internal error, or infinite weights when the camera's own terms are 0 too).
MIN_SIGMA_M = 1e-5
MIN_SIGMA_COLOR = 1e-4
#: Largest colour noise: HSV distances between two colours are below 2.
MAX_SIGMA_COLOR = 10.0
#: Largest tempering: more points than any frame gives the filter.
MAX_EFFECTIVE_POINTS = 100_000.0


@dataclass(frozen=True)
class SensorModel:
    """Parameters of p(z | s). Distances in metres; ``sigma_color`` in colour-distance units."""

    radius: float = 0.08
    k: int = 20
    depth_sigma_base: float = KINECT_SIGMA_BASE
    depth_sigma_quadratic: float = 0.00115
    map_sigma: float = 0.005
    sigma_color: float = 0.28
    outlier: float = 0.10
    use_color: bool = True
    weighting: Literal["product", "sum"] = "product"
    effective_points: float = 17.0

    def __post_init__(self) -> None:
        check_field_types(self, "sensor")
        check_range("sensor.radius", self.radius, MIN_RADIUS, MAX_RADIUS)
        check_range("sensor.map_sigma", self.map_sigma, MIN_SIGMA_M, MAX_SIGMA_M)
        check_range("sensor.sigma_color", self.sigma_color, MIN_SIGMA_COLOR, MAX_SIGMA_COLOR)
        check_range("sensor.effective_points", self.effective_points, 0.0, MAX_EFFECTIVE_POINTS, open_low=True)
        for name in ("depth_sigma_base", "depth_sigma_quadratic"):
            check_range(f"sensor.{name}", getattr(self, name), 0.0, MAX_SIGMA_M)
        if self.weighting not in WEIGHTINGS:
            raise ConfigError(f"sensor.weighting: expected one of {WEIGHTINGS}, got {self.weighting!r}")
        if not 0.0 < self.outlier < 1.0:
            raise ConfigError(f"sensor.outlier: expected a probability in (0, 1), got {self.outlier}")
        if not 1 <= self.k <= 64:
            raise ConfigError(f"sensor.k: expected 1..64 neighbours, got {self.k}")

    def depth_sigma(self, depth: F32 | F64) -> F64:
        """Distance sigma (m,) for points at ``depth`` metres: Kinect noise (a + b (z - 0.4)^2) and map."""
        sensor = depth_noise_sigma(depth, self.depth_sigma_base, self.depth_sigma_quadratic)
        return np.sqrt(sensor**2 + self.map_sigma**2)

    def weight_scale(self, n_points: int) -> float:
        """Factor from the log-likelihood of ``n_points`` points to the particles' log-weights."""
        if self.weighting == "sum" or n_points == 0:
            return 1.0
        return min(1.0, self.effective_points / n_points)


@lru_cache(maxsize=8)
def _score_table(outlier: float, use_sum: bool) -> F32:
    return score_table(outlier, use_sum)


def kernel_arrays(index: NeighbourIndex, model: SensorModel) -> Any:
    """The index's kernel arrays as the fused kernel takes them: the approximate field's with the table
    of this model's point term (built once per outlier and weighting), every other index's as they are."""
    arrays = index.kernel_arrays()
    if isinstance(arrays, FieldArrays):
        return ScoredField(arrays, _score_table(model.outlier, model.weighting == "sum"), FIELD_SCORING_STAMP)
    return arrays


#: The correction CHUNK was measured at: the default radius (m) and points per frame. A query's candidates
#: grow with the radius squared (the map's surfaces within it), a particle's queries with the points.
CHUNK_RADIUS, CHUNK_POINTS = 0.08, 300


def correction_chunk(radius: float, points: int) -> int:
    """Particles per compiled correction call: CHUNK at the workload it was measured at or less, fewer
    as the work per particle grows, so that a signal waits about as long whatever the model asks (5 m
    at the octree, one call for 200 particles, took 2.9 s to stop on Ctrl-C; cut, 0.4 s:
    benchmarks/bench_stop.py)."""
    cost = (max(radius, CHUNK_RADIUS) / CHUNK_RADIUS) ** 2 * max(points, CHUNK_POINTS) / CHUNK_POINTS
    return max(1, int(CHUNK / cost))


def likelihood_call(
    index: NeighbourIndex, model: SensorModel, T_base_camera: F64, obs: Observation, states: F64, out: F64
) -> KernelCall:
    """The fused kernel with this iteration's arguments, writing log-likelihoods of ``states`` (D, N)
    into ``out`` (N,); built once per iteration and shared by every thread."""
    if model.radius > index.radius + 1e-9:
        raise ConfigError(f"sensor radius {model.radius} m exceeds the index's radius {index.radius} m")
    inv2s2 = (0.5 / model.depth_sigma(obs.points[:, 2]) ** 2).astype(np.float32)
    inv2c2 = 0.5 / model.sigma_color**2 if model.use_color else 0.0
    args = (kernel_arrays(index, model), states, np.ascontiguousarray(T_base_camera, np.float64), obs.points,
            obs.hsv, inv2s2, float(model.radius), int(model.k), float(inv2c2), float(model.outlier),
            model.weighting == "sum", out)
    return KernelCall(lk.log_likelihood, args, "correct", correction_chunk(model.radius, len(obs)))


def log_likelihood(
    index: NeighbourIndex, model: SensorModel, T_base_camera: F64, obs: Observation, states: F64
) -> F64:
    """Log-likelihood (N,) of every particle in ``states`` (D, N), on the calling thread."""
    out = np.empty(states.shape[1])
    likelihood_call(index, model, T_base_camera, obs, np.ascontiguousarray(states), out)(0, states.shape[1])
    return out
