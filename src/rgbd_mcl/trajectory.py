"""Timestamped pose sequences and the TUM trajectory format.

A TUM file holds one pose per line, ``timestamp tx ty tz qx qy qz qw`` (seconds, metres, unit quaternion
in xyzw order), with ``#`` comment lines; it is what the TUM RGB-D benchmark, evo and most SLAM systems
read and write. Poses are ``T_world_frame``: each maps points in the tracked frame (robot base or camera)
to the world (map) frame. Files are written with shortest round-trip float formatting, so reading back
gives bit-identical numbers.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Self

import numpy as np
from numpy.typing import ArrayLike

from rgbd_mcl._files import replacing
from rgbd_mcl._limits import MAX_POSITION_M, QUAT_NORM_TOL, LimitError, memory_budget, read_regular_file
from rgbd_mcl._types import F64
from rgbd_mcl._validate import decimal
from rgbd_mcl.errors import DatasetError
from rgbd_mcl.geometry import (
    matrix_from_planar,
    matrix_from_xyz_quat,
    planar_from_matrix,
    xyz_quat_from_matrix,
)

PathLike = str | os.PathLike[str]

TUM_HEADER = "# timestamp tx ty tz qx qy qz qw"
#: "The pose at this stamp" (seconds): beyond a trajectory's ends, a stamp this close to the end sample
#: takes it (a clock's jitter between two sensors) ...
POSE_TOLERANCE_S = 0.02
#: ... and between two samples at most this far apart it is interpolated; farther apart they leave a gap
#: (a dropped stream, not a low rate: 2 Hz odometry is still read).
POSE_MAX_GAP_S = 0.5
#: Stamps this close to a sample take the sample itself, bit for bit.
_SAME_STAMP_S = 1e-9


def poses_at(times: F64, poses: F64, stamps: F64, tolerance: float = POSE_TOLERANCE_S,
             max_gap: float = POSE_MAX_GAP_S) -> F64:
    """Poses (m, 4, 4) at ``stamps`` from samples ``poses`` (n, 4, 4) at strictly increasing ``times``: the
    one policy of every pose source (a TUM folder's ground truth and odometry, an odometry file, a bag's
    odometry and ground truth, the node's odometry).

    A stamp within 1 ns of a sample takes that sample, bit for bit; between two samples at most
    ``max_gap`` apart, translation linear and rotation slerped (the shortest arc); up to ``tolerance``
    beyond either end, the end's pose. Any other stamp (before, after, or in a gap) gets a NaN row: what
    that means (an error, a frame left unscored, a frame that waits) is the caller's.
    """
    times = np.asarray(times, np.float64)
    stamps = np.asarray(stamps, np.float64)
    out = np.full((len(stamps), 4, 4), np.nan)
    n = len(times)
    if n == 0 or len(stamps) == 0:
        return out
    after = np.clip(np.searchsorted(times, stamps), 0, n - 1)
    before = np.clip(after - 1, 0, n - 1)
    gap_before, gap_after = np.abs(stamps - times[before]), np.abs(times[after] - stamps)
    nearest = np.where(gap_before <= gap_after, before, after)
    distance = np.minimum(gap_before, gap_after)
    same = distance <= _SAME_STAMP_S
    out[same] = poses[nearest[same]]
    inside = (stamps > times[0]) & (stamps < times[-1])
    between = ~same & inside & (times[after] - times[before] <= max_gap)
    ends = ~same & ~inside & (distance <= tolerance)
    out[ends] = poses[nearest[ends]]
    if between.any():
        from scipy.spatial.transform import Rotation, Slerp  # here: --help must not load scipy

        q = stamps[between]
        out[between, :3, :3] = Slerp(times, Rotation.from_matrix(poses[:, :3, :3]))(q).as_matrix()
        out[between, :3, 3] = np.stack([np.interp(q, times, poses[:, i, 3]) for i in range(3)], axis=1)
        out[between, 3] = (0.0, 0.0, 0.0, 1.0)
    return out


@dataclass(frozen=True)
class Trajectory:
    """``timestamps`` (n,) float64 seconds, strictly increasing; ``poses`` (n, 4, 4) float64 T_world_frame."""

    timestamps: F64
    poses: F64

    def __post_init__(self) -> None:
        # Own read-only copies, so the value cannot change behind a caller's back.
        t = np.array(self.timestamps, dtype=np.float64)
        T = np.array(self.poses, dtype=np.float64)
        if t.ndim != 1:
            raise DatasetError(f"trajectory timestamps: expected shape (n,), got {t.shape}")
        if T.shape != (len(t), 4, 4):
            raise DatasetError(f"trajectory poses: expected shape ({len(t)}, 4, 4), got {T.shape}")
        if not (np.isfinite(t).all() and np.isfinite(T).all()):
            raise DatasetError("trajectory: expected finite timestamps and poses, found NaN or inf")
        R = T[:, :3, :3]
        off_rigid = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(initial=0.0)
        if off_rigid > 1e-6 or np.abs(T[:, 3] - (0.0, 0.0, 0.0, 1.0)).max(initial=0.0) > 0.0:
            raise DatasetError(
                f"trajectory poses: expected rigid transforms (orthonormal R, last row 0 0 0 1), "
                f"R^T R deviates from I by {off_rigid:.3g}"
            )
        if len(t) > 1 and not (np.diff(t) > 0).all():
            i = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
            raise DatasetError(f"trajectory timestamps: expected strictly increasing, t[{i}] <= t[{i - 1}]")
        t.flags.writeable = False
        T.flags.writeable = False
        object.__setattr__(self, "timestamps", t)
        object.__setattr__(self, "poses", T)

    def __len__(self) -> int:
        return int(self.timestamps.shape[0])

    @classmethod
    def from_xyz_quat(cls, timestamps: ArrayLike, xyz: ArrayLike, quat_xyzw: ArrayLike) -> Trajectory:
        """From translations (n, 3) metres and unit quaternions (n, 4) in xyzw order."""
        T = matrix_from_xyz_quat(np.asarray(xyz, np.float64), np.asarray(quat_xyzw, np.float64))
        return cls(np.asarray(timestamps, np.float64), T.reshape(-1, 4, 4))

    @classmethod
    def from_planar(cls, timestamps: ArrayLike, xy_yaw: ArrayLike) -> Trajectory:
        """From planar poses (n, 3): x, y metres and yaw radians; z, roll and pitch are zero."""
        planar = np.asarray(xy_yaw, np.float64).reshape(-1, 3)
        T = matrix_from_planar(planar[:, 0], planar[:, 1], planar[:, 2]).reshape(-1, 4, 4)
        return cls(np.asarray(timestamps, np.float64), T)

    def to_planar(self) -> F64:
        """Planar poses (n, 3): x, y metres and yaw radians; z, roll and pitch are dropped."""
        return planar_from_matrix(self.poses).reshape(-1, 3)

    def to_xyz_quat(self) -> tuple[F64, F64]:
        """Translations (n, 3) metres and quaternions (n, 4), xyzw order with w >= 0."""
        xyz, q = xyz_quat_from_matrix(self.poses)
        return xyz.reshape(-1, 3), q.reshape(-1, 4)

    @property
    def positions(self) -> F64:
        """Translations (n, 3) metres, a view of the poses."""
        return self.poses[:, :3, 3]

    def subset(self, indices: np.ndarray) -> Trajectory:
        """The poses at ``indices`` (or a boolean mask), which must keep time order."""
        return Trajectory(self.timestamps[indices], self.poses[indices])

    def poses_at(self, stamps: F64, tolerance: float = POSE_TOLERANCE_S) -> F64:
        """The poses (m, 4, 4) at ``stamps`` by the one policy of ``poses_at``: NaN rows in gaps."""
        return poses_at(self.timestamps, self.poses, stamps, tolerance)


# ---------------------------------------------------------------------------------------------- reading


#: Largest text input (trajectory, index, intrinsics file): a day of 30 Hz poses is about 200 MB.
_TEXT_MAX = 512 << 20


def read_text(path: Path, what: str) -> str:
    """A UTF-8 text file whole, of at most 512 MiB (or the memory budget if smaller), less the byte-order
    mark an editor may put first; every failure is a DatasetError naming the file and ``what`` it is."""
    try:
        # bounded and regular files only: /dev/zero never ends, a FIFO blocks until someone writes
        return read_regular_file(path, min(_TEXT_MAX, memory_budget())).decode("utf-8-sig")
    except LimitError as e:
        raise DatasetError(f"{path}: {what}: {e}") from e
    except FileNotFoundError as e:
        raise DatasetError(f"{path}: no such {what}") from e
    except IsADirectoryError as e:
        raise DatasetError(f"{path}: expected a {what}, found a directory") from e
    except OSError as e:
        raise DatasetError(f"{path}: cannot read {what}: {e}") from e
    except UnicodeDecodeError as e:
        raise DatasetError(f"{path}: {what} is not UTF-8 text: {e}") from e


def read_tum(path: PathLike, *, quat_tol: float = QUAT_NORM_TOL) -> Trajectory:
    """Read a TUM trajectory file; errors name the file and line.

    Quaternions within ``quat_tol`` of unit norm are normalised; others (and zero ones) are errors, as
    are lines without 8 numbers, non-finite values and timestamps that do not strictly increase.
    """
    p = Path(path)
    text = read_text(p, "trajectory file")
    rows: list[list[float]] = []
    previous = -math.inf
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        row = _parse_tum_line(p, number, line, quat_tol)
        if not row[0] > previous:
            raise DatasetError(
                f"{p}:{number}: timestamp {row[0]!r} is not after the previous {previous!r}; expected "
                "strictly increasing timestamps"
            )
        previous = row[0]
        rows.append(row)
    table = np.array(rows, dtype=np.float64).reshape(-1, 8)
    return Trajectory.from_xyz_quat(table[:, 0], table[:, 1:4], table[:, 4:8])


def _parse_tum_line(path: Path, number: int, line: str, quat_tol: float) -> list[float]:
    words = line.split()
    if len(words) != 8:
        raise DatasetError(
            f"{path}:{number}: {len(words)} columns; expected 8 (timestamp tx ty tz qx qy qz qw)"
        )
    try:
        row = [decimal(w) for w in words]
    except ValueError as e:
        raise DatasetError(f"{path}:{number}: non-numeric value ({e}); expected 8 numbers") from e
    if not all(math.isfinite(v) for v in row):
        raise DatasetError(f"{path}:{number}: NaN or inf value; expected finite numbers")
    far = max(abs(v) for v in row[1:4])
    if far > MAX_POSITION_M:
        raise DatasetError(f"{path}:{number}: a position {far:.3g} m from the origin; expected at most "
                           f"{MAX_POSITION_M:.0e} m (UTM northings are below 1e7)")
    norm = math.sqrt(sum(v * v for v in row[4:8]))
    if norm < 1e-6:
        raise DatasetError(f"{path}:{number}: zero quaternion; expected a unit quaternion qx qy qz qw")
    if abs(norm - 1.0) > quat_tol:
        raise DatasetError(
            f"{path}:{number}: quaternion norm {norm:.6g}; expected a unit quaternion qx qy qz qw "
            f"(norm within {quat_tol} of 1)"
        )
    row[4:8] = [v / norm for v in row[4:8]]
    return row


# ---------------------------------------------------------------------------------------------- writing


def _tum_line(timestamp: float, T: F64) -> str:
    xyz, q = xyz_quat_from_matrix(np.asarray(T, float))
    # repr is the shortest text that parses back to the same float64.
    return " ".join(repr(float(v)) for v in (timestamp, *xyz, *q)) + "\n"


def write_tum(path: PathLike, trajectory: Trajectory) -> None:
    """Write a TUM file (header comment, then one line per pose); replaces the file atomically."""
    p = Path(path)
    lines = [TUM_HEADER + "\n"]
    lines += [_tum_line(t, T) for t, T in zip(trajectory.timestamps.tolist(), trajectory.poses, strict=True)]
    try:
        with replacing(p) as tmp:
            tmp.write_text("".join(lines), encoding="utf-8")
    except OSError as e:
        raise DatasetError(f"{p}: cannot write trajectory file: {e}") from e


class TumWriter:
    """Appends one pose per :meth:`write` to a TUM file and flushes each line.

    Each line reaches the operating system when written, so a run that is interrupted (crash, Ctrl-C,
    killed process) leaves a file that :func:`read_tum` reads, holding every pose written so far. Pass
    ``fsync=True`` to also survive a power loss, at the cost of one disk sync per pose.

    >>> with TumWriter("estimate.txt") as out:  # doctest: +SKIP
    ...     out.write(t, T_world_base)
    """

    def __init__(self, path: PathLike, *, fsync: bool = False) -> None:
        self.path = Path(path)
        self._fsync = fsync
        self._last = -math.inf
        self.count = 0
        try:
            self._file: IO[str] | None = open(self.path, "w", encoding="utf-8")  # noqa: SIM115
        except OSError as e:
            raise DatasetError(f"{self.path}: cannot open trajectory file for writing: {e}") from e
        self._emit(TUM_HEADER + "\n")

    def write(self, timestamp: float, T: F64) -> None:
        """Append the pose ``T`` (4, 4) at ``timestamp`` seconds, which must be after the previous one."""
        T = np.asarray(T, float)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise DatasetError(f"{self.path}: pose must be a finite (4, 4) matrix, got shape {T.shape}")
        timestamp = float(timestamp)
        if not (math.isfinite(timestamp) and timestamp > self._last):
            raise DatasetError(
                f"{self.path}: timestamp {timestamp!r} is not after the previous {self._last!r}; expected "
                "strictly increasing finite timestamps"
            )
        self._emit(_tum_line(timestamp, T))
        self._last = timestamp
        self.count += 1

    def write_planar(self, timestamp: float, x: float, y: float, yaw: float) -> None:
        """Append a planar pose: x, y metres, yaw radians (z, roll, pitch zero)."""
        self.write(timestamp, matrix_from_planar(x, y, yaw))

    def _emit(self, text: str) -> None:
        if self._file is None:
            raise DatasetError(f"{self.path}: trajectory writer is closed")
        try:
            self._file.write(text)  # one flush per whole line, so a killed process leaves whole lines
            self._file.flush()
            if self._fsync:
                os.fsync(self._file.fileno())
        except OSError as e:
            raise DatasetError(f"{self.path}: cannot write trajectory file: {e}") from e

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
