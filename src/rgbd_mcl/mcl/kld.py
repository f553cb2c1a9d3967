"""Adaptive particle counts: KLD sampling (Fox 2003; nav2_amcl's and Beluga's resampling).

A set of n samples approximates the posterior well, with probability 1 - delta, when the Kullback-Leibler
distance between the sampled and the true distribution stays below ``epsilon``. Over a histogram of the
state space with k occupied bins that takes (Wilson-Hilferty's approximation of the chi-square quantile)

    n(k) = (k - 1) / (2 epsilon) * (1 - 2 / (9 (k - 1)) + sqrt(2 / (9 (k - 1))) z_{1-delta})^3

samples. KLD sampling draws from the weights one sample at a time and stops once n >= n(k) for the bins
the draws occupy so far: a posterior spread over the whole floor (global localization) keeps many
particles, a converged one few. Here the draws only set the count; the configured resampling scheme
then picks that many parents, so the adaptive filter resamples as the fixed one does, and the draws
follow that scheme's own sampling distribution (kld_particle_count).

The draws come from a generator keyed by (seed, iteration), on the calling thread: the count is the same
for any executor and thread count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rgbd_mcl._limits import PARTICLE_LIMIT, max_particles
from rgbd_mcl._types import F64, I64
from rgbd_mcl._validate import check_field_types, check_range
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.mcl._random import drawn
from rgbd_mcl.mcl.estimation import normalised_weights
from rgbd_mcl.mcl.state import PLANAR_DIM

_KLD = 0x4B1D


#: Finest bin (m, rad): a millimetre or a milliradian; finer, every particle is a bin of its own.
MIN_BIN = 0.001


@dataclass(frozen=True)
class KLDConfig:
    """Bounds and resolution of KLD sampling. ``epsilon`` and ``z`` (the standard normal's 1 - delta
    quantile; 2.326 for delta = 0.01) as nav2_amcl's pf_err and pf_z; bins ``bin_xy`` metres across
    (also along z) and ``bin_angle`` radians (yaw, or each rotation-vector axis), nav2's 0.5 m, 10 deg."""

    min_particles: int = 200
    max_particles: int = 5000
    epsilon: float = 0.05
    z: float = 2.326
    bin_xy: float = 0.5
    bin_angle: float = float(np.deg2rad(10.0))
    #: The next set keeps at least this share of the current one. One frame whose tempered weights pile
    #: onto a few particles would otherwise end a global search at once (KLD reads a peaked posterior as
    #: a converged one); halving per iteration gives the search a few frames to confirm the place, as
    #: the recovery's shrink does (rgbd_mcl.mcl.recovery). 0 lets the count drop freely (nav2_amcl).
    keep_share: float = 0.5

    def __post_init__(self) -> None:
        check_field_types(self, "adaptive")
        check_range("adaptive.max_particles", self.max_particles, 4, max_particles(),
                    why=f" ({PARTICLE_LIMIT})")
        check_range("adaptive.bin_xy", self.bin_xy, MIN_BIN, 100.0)
        check_range("adaptive.bin_angle", self.bin_angle, MIN_BIN, math.pi)
        if not 4 <= self.min_particles <= self.max_particles:
            raise ConfigError(f"particles: expected 4 <= min_particles <= max_particles, got "
                              f"{self.min_particles}, {self.max_particles}")
        if not (0.0 < self.epsilon < 1.0 and self.z > 0.0):
            raise ConfigError(f"kld: expected epsilon in (0, 1) and z > 0, got {self.epsilon}, {self.z}")
        if not 0.0 <= self.keep_share <= 1.0:
            raise ConfigError(f"kld keep_share: expected a share in [0, 1], got {self.keep_share}")


def kld_bound(k: I64 | int, epsilon: float, z: float) -> F64:
    """Samples n(k) that keep the KL distance below ``epsilon`` with the quantile ``z``, for k bins."""
    k1 = np.maximum(np.asarray(k, np.float64) - 1.0, 1e-12)
    a = 2.0 / (9.0 * k1)
    return np.where(k1 < 1.0, 0.0, k1 / (2.0 * epsilon) * (1.0 - a + np.sqrt(a) * z) ** 3)


def state_bins(states: F64, config: KLDConfig) -> I64:
    """A bin id (N,) per particle of states (3 or 7, N): positions by ``bin_xy``, yaw (planar) or the
    rotation vector (6-DOF) by ``bin_angle``."""
    if states.shape[0] == PLANAR_DIM:
        cells = np.vstack([np.floor(states[:2] / config.bin_xy), np.floor(states[2] / config.bin_angle)])
    else:
        from scipy.spatial.transform import Rotation  # lazily: scipy.spatial is slow to import

        rotvec = Rotation.from_quat(states[3:].T).as_rotvec().T
        cells = np.vstack([np.floor(states[:3] / config.bin_xy), np.floor(rotvec / config.bin_angle)])
    _, ids = np.unique(cells.astype(np.int64), axis=1, return_inverse=True)
    return np.asarray(ids, np.int64).ravel()


def kld_particle_count(
    states: F64, log_weights: F64, config: KLDConfig, seed: int, iteration: int, pool: I64 | None = None
) -> int:
    """How many particles the next set needs: draws until the count meets the KLD bound of the bins drawn
    so far, within [min_particles, max_particles] and at least ``keep_share`` of the current set.

    The draws follow the distribution the resampler samples from: the weights, or uniformly the parents
    ``pool`` a rank-based scheme picks (the paper's keeps the best half whatever their weights, so a
    search spread over several places stays large until the ranks themselves agree on one)."""
    u = drawn(lambda rng: rng.random(config.max_particles), seed, iteration, _KLD)
    if pool is not None:
        draws = np.asarray(pool)[np.minimum((u * len(pool)).astype(np.int64), len(pool) - 1)]
    else:
        cdf = np.cumsum(normalised_weights(log_weights))
        cdf /= cdf[-1]
        draws = np.minimum(np.searchsorted(cdf, u, side="right"), cdf.size - 1)
    bins = state_bins(states, config)[draws]
    first = np.zeros(draws.size, bool)
    first[np.unique(bins, return_index=True)[1]] = True
    occupied = np.cumsum(first)  # bins occupied by the first n draws, n = 1 .. max_particles
    n = np.arange(1, draws.size + 1)
    floor = max(config.min_particles, math.ceil(config.keep_share * states.shape[1]))
    enough = (n >= kld_bound(occupied, config.epsilon, config.z)) & (n >= floor)
    return int(n[np.argmax(enough)]) if enough.any() else config.max_particles
