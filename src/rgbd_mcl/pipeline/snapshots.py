"""Particle snapshots: the weighted particle set of chosen iterations, in one ``particles.npz`` per run.

Saved: the first iteration, every ``every``-th, the iteration the filter converged at (ConvergenceWatch)
and the last. The set is the one the estimate was
taken from, before resampling, so the weights mean something. The file is rewritten atomically (a
temporary file, then rename) at each snapshot, so an interrupted run keeps a valid file with all the
snapshots so far; the last iteration's set is added when the writer closes, also after an interrupt.

Layout (plain arrays, no pickle; ``numpy.load`` reads it): ``iteration`` (k,), ``timestamp`` (k,),
``reason`` (k,) text ("first", "every", "converged", "last", joined with "+"), ``offsets`` (k + 1,) and,
for snapshot i, rows ``offsets[i]:offsets[i+1]`` of ``poses`` (sum N, 6) float32 x, y, z, roll, pitch,
yaw of base_link in the map (metres, radians) and ``weights`` (sum N,) float32, normalised per snapshot.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import Self

import numpy as np

from rgbd_mcl._files import replacing
from rgbd_mcl._limits import NPZ_ERRORS, LimitError, check_inflation, read_npy
from rgbd_mcl._types import F64
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.geometry import invert, xyz_rpy_from_matrix
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.mcl.state import PLANAR_DIM, PLANAR_ROWS, matrices_from_states
from rgbd_mcl.pipeline.run import Record

#: The filter counts as converged once, for CONVERGED_HOLD iterations in a row, the dominant cluster has
#: held CONVERGED_WEIGHT of the weight and the estimate has moved as odometry says, within
#: CONVERGED_JUMP metres per step: a global start's first peaked weights put 90 % in one cluster at
#: once, often at the wrong place, and the estimate then jumps.
CONVERGED_WEIGHT = 0.9
CONVERGED_HOLD = 5
CONVERGED_JUMP = 0.1
FILE_NAME = "particles.npz"


class ConvergenceWatch:
    """Fed one iteration at a time; says at which iteration the filter converged (see CONVERGED_*)."""

    def __init__(self) -> None:
        self.iteration: int | None = None
        self._held = 0
        self._previous: tuple[F64, F64 | None] | None = None

    def update(self, record: Record, T_odom_base: F64 | None = None) -> bool:
        """True exactly once: at the iteration that completes the hold."""
        if self.iteration is not None:
            return False
        steady = record.estimate.cluster_weight >= CONVERGED_WEIGHT
        if steady and self._previous is not None:
            T_est, T_odom = self._previous
            moved = (invert(T_est) @ record.T_map_base)[:3, 3]
            expected = np.zeros(3) if T_odom is None or T_odom_base is None else (invert(T_odom) @ T_odom_base)[:3, 3]
            steady = float(np.linalg.norm(moved - expected)) <= CONVERGED_JUMP
        self._previous = (record.T_map_base, T_odom_base)
        self._held = self._held + 1 if steady else 0
        if self._held >= CONVERGED_HOLD:
            self.iteration = record.iteration
            return True
        return False


def converged_iteration(records: list[Record], T_odom: F64 | None = None) -> int | None:
    """The iteration at which the filter converged (ConvergenceWatch, with the odometry T_odom (n, 4, 4)
    of the records' frames when known); None: never."""
    watch = ConvergenceWatch()
    for i, record in enumerate(records):
        if watch.update(record, None if T_odom is None or i >= len(T_odom) else T_odom[i]):
            break
    return watch.iteration


def pose_rows(states: F64) -> F64:
    """(N, 6) x, y, z, roll, pitch, yaw from filter states (D, N), planar or 6-DOF."""
    if states.shape[0] == PLANAR_DIM:
        out = np.zeros((states.shape[1], 6))
        out[:, list(PLANAR_ROWS)] = states.T
        return out
    xyz, rpy = xyz_rpy_from_matrix(matrices_from_states(states))  # the 6-DOF rows hold a quaternion
    return np.hstack([xyz.reshape(-1, 3), rpy.reshape(-1, 3)])


class ParticleSnapshots:
    """A run observer (rgbd_mcl.pipeline.run.RunObserver) that writes snapshots to ``path``."""

    def __init__(self, path: str | os.PathLike[str], every: int = 10) -> None:
        if every < 0:
            raise ValueError(f"every: expected a whole number of iterations >= 0, got {every}")
        self.path = Path(path)
        self.every = every
        self._meta: list[tuple[int, float, str]] = []
        self._poses: list[np.ndarray] = []
        self._weights: list[np.ndarray] = []
        self._watch = ConvergenceWatch()
        self._last: tuple[int, float, F64, F64] | None = None

    def __call__(self, localizer: Localizer, record: Record, step: Step) -> None:
        states, weights = localizer.filter.weighted_particles()
        reasons = []
        if not self._meta:
            reasons.append("first")
        if self.every and record.iteration % self.every == 0 and self._meta:
            reasons.append("every")
        if self._watch.update(record, step.T_odom_base):
            reasons.append("converged")
        if reasons:
            self._add(record.iteration, record.timestamp, "+".join(reasons), states, weights)
            self._last = None
        else:  # a copy: the next predict-only step moves these arrays in place
            self._last = (record.iteration, record.timestamp, states.copy(), weights.copy())

    def _add(self, iteration: int, stamp: float, reason: str, states: F64, weights: F64) -> None:
        self._meta.append((iteration, stamp, reason))
        self._poses.append(pose_rows(states).astype(np.float32))
        self._weights.append(np.asarray(weights, np.float32))
        self.write()

    def write(self) -> None:
        """Write every snapshot so far, atomically."""
        if not self._meta:
            return
        sizes = [len(w) for w in self._weights]
        with replacing(self.path) as tmp, open(tmp, "wb") as f:
            np.savez(f, iteration=np.array([m[0] for m in self._meta], np.int64),
                     timestamp=np.array([m[1] for m in self._meta], np.float64),
                     reason=np.array([m[2] for m in self._meta]),
                     offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
                     poses=np.concatenate(self._poses), weights=np.concatenate(self._weights))

    def close(self) -> None:
        """Add the last iteration (unless it is saved already) and write the file."""
        if self._last is not None:
            iteration, stamp, states, weights = self._last
            self._last = None
            self._add(iteration, stamp, "last", states, weights)
        elif self._meta and "last" not in self._meta[-1][2]:
            i, stamp, reason = self._meta[-1]
            self._meta[-1] = (i, stamp, reason + "+last")
            self.write()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Snapshot:
    """One snapshot read back: ``poses`` (N, 6), ``weights`` (N,)."""

    def __init__(self, iteration: int, timestamp: float, reason: str, poses: F64, weights: F64) -> None:
        self.iteration, self.timestamp, self.reason = iteration, timestamp, reason
        self.poses, self.weights = poses, weights


def read_snapshots(path: str | os.PathLike[str]) -> list[Snapshot]:
    """The snapshots of a ``particles.npz``, in iteration order. Each array is read within the memory
    budget (rgbd_mcl._limits.read_npy: a small file of deflated zeros cannot claim gigabytes) and the
    layout is checked whole, so a damaged or foreign file is a LimitError (a ValueError) naming what is
    wrong, not a plot of garbage."""
    try:
        arrays = _snapshot_arrays(path)
    except LimitError:
        raise
    except NPZ_ERRORS as e:
        raise LimitError(f"not a readable .npz archive: {e}") from e
    iteration, off, poses, weights = arrays["iteration"], arrays["offsets"], arrays["poses"], arrays["weights"]
    k = iteration.shape[0] if iteration.ndim == 1 else -1
    shapes = {"iteration": (k,), "timestamp": (k,), "reason": (k,), "offsets": (k + 1,)}
    for name, shape in shapes.items():
        if arrays[name].shape != shape:
            raise LimitError(f"array {name!r} has shape {arrays[name].shape}; expected {shape} for {k} snapshots")
    n = poses.shape[0] if poses.ndim == 2 else -1
    if poses.shape != (n, 6) or weights.shape != (n,):
        raise LimitError(f"arrays 'poses' {poses.shape} and 'weights' {weights.shape}; expected (N, 6) and (N,)")
    if off.dtype.kind not in "ui" or off[0] != 0 or off[-1] != n or (np.diff(off) < 0).any():
        raise LimitError(f"array 'offsets' {off[:4].tolist()}...; expected whole numbers from 0 rising to {n}")
    return [Snapshot(int(it), float(t), str(r), poses[off[i]:off[i + 1]].astype(np.float64),
                     weights[off[i]:off[i + 1]].astype(np.float64))
            for i, (it, t, r) in enumerate(zip(iteration, arrays["timestamp"], arrays["reason"], strict=True))]


def _snapshot_arrays(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    arrays = {}
    with zipfile.ZipFile(path) as zf:
        for name in ("iteration", "timestamp", "reason", "offsets", "poses", "weights"):
            try:
                info = zf.getinfo(f"{name}.npy")
            except KeyError:
                raise LimitError(f"no array {name!r}") from None
            check_inflation(info, name)  # the package writes it stored; a deflated member may be a bomb
            with zf.open(info) as f:
                arrays[name] = read_npy(f, name, kinds="U" if name == "reason" else "uif")
    return arrays
