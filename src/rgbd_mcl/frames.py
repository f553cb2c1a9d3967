"""Frames of a user's recording: the camera's mount on the base and the world's up axis.

``transform_from_text`` reads a T_base_camera (REP-103/105: ``base_link -> camera``) the way ROS users
write one: seven numbers ``x y z qx qy qz qw`` (metres, unit quaternion xyzw, as ``static_transform_publisher``
and TUM files hold them), or a file with one such line or a 4x4 matrix (``#`` comment lines allowed).

``UpAxis`` lets the planar state and global localization work on a map whose world is not z-up (SUN3D
and many SLAM systems are y-up): the pipeline rotates map and poses into a z-up *working* frame, runs
there, and rotates its outputs back, so they stay in the map's own frame. Odometry needs no rotation: the
filter only uses its increments, which are expressed in the base frame.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

from rgbd_mcl._limits import QUAT_NORM_TOL, LimitError, read_regular_file
from rgbd_mcl._types import F64
from rgbd_mcl._validate import decimals
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import is_rigid
from rgbd_mcl.map.point_map import ColorPointMap

UP_AXES = ("x", "y", "z", "-x", "-y", "-z")
#: A planar state's start pose more tilted than this (degrees) is not a ground robot's base.
MAX_PLANAR_TILT_DEG = 10.0

#: A mount file holds a line or a 4x4 matrix: a few hundred bytes, so a megabyte is not one.
MOUNT_FILE_LIMIT = 1 << 20
_TRANSFORM_LAYOUTS = "7 numbers 'x y z qx qy qz qw', or a file with one such line or a 4x4 matrix"


def _pose_from_values(values: F64, what: str, source: str) -> F64:
    """T (4, 4) from x y z qx qy qz qw; a quaternion within QUAT_NORM_TOL of unit length is normalised."""
    from rgbd_mcl.geometry import matrix_from_xyz_quat

    q = values[3:]
    finite = bool(np.isfinite(values).all())
    norm = math.hypot(*q) if finite else math.nan  # hypot: no overflow warning at 1e300
    if not finite or abs(norm - 1.0) > QUAT_NORM_TOL:
        got = f"quaternion norm {norm:.4g}" if finite else "a value that is not finite"
        raise ConfigError(f"{what}: {source}: expected finite numbers and a unit quaternion qx qy qz qw, "
                          f"got {got}")
    return np.asarray(matrix_from_xyz_quat(values[:3], q / norm))


def pose_from_text(text: str, what: str = "--init") -> F64:
    """T (4, 4) from "x y z qx qy qz qw" (metres, unit quaternion xyzw), as --init and the ROS 2 node's
    initial_pose take it."""
    try:
        values = np.array(decimals(text))
    except ValueError as e:
        raise ConfigError(f"{what}: expected 7 finite numbers 'x y z qx qy qz qw', got {text!r}") from e
    if values.size != 7:
        raise ConfigError(f"{what}: expected 7 finite numbers 'x y z qx qy qz qw', got {text!r}")
    return _pose_from_values(values, what, repr(text))


def transform_from_text(text: str | os.PathLike[str], what: str = "--base-to-camera") -> F64:
    """T (4, 4) from seven numbers or from a file holding one line of seven numbers or a 4x4 matrix.

    A 4x4 matrix must be rigid (orthonormal rotation, last row 0 0 0 1); a quaternion is normalised
    when it is within QUAT_NORM_TOL of unit length. Errors name ``what`` and the accepted layouts."""
    source = str(text)
    path = Path(source)
    rows: list[list[float]]
    try:
        if path.is_file():
            text_read = read_regular_file(path, MOUNT_FILE_LIMIT).decode("utf-8-sig")
            lines = [ln for ln in text_read.splitlines()
                     if ln.strip() and not ln.lstrip().startswith("#")]
            source = str(path)
            rows = [decimals(ln) for ln in lines]
        else:
            rows = [decimals(source)]
    except LimitError as e:  # these two before their base class, ValueError
        raise ConfigError(f"{what}: {source}: over {MOUNT_FILE_LIMIT:,} bytes; expected {_TRANSFORM_LAYOUTS}") from e
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{what}: cannot read {source}: {e}") from e
    except ValueError as e:
        hint = "" if path.is_file() or len(source.split()) > 1 else (
            " (not a regular file: a folder, FIFO or device)" if path.exists() else " (no such file either)")
        raise ConfigError(f"{what}: cannot read {source!r}{hint}; expected {_TRANSFORM_LAYOUTS}") from e
    shape = [len(r) for r in rows]
    if shape == [7]:
        return _pose_from_values(np.array(rows[0]), what, source)
    if shape in ([4, 4, 4, 4], [4, 4, 4]):
        T = np.eye(4)
        T[: len(rows)] = np.array(rows)
        if not is_rigid(T):
            raise ConfigError(f"{what}: {source}: expected a rigid 4x4 transform (orthonormal rotation, "
                              "last row 0 0 0 1)")
        return T
    raise ConfigError(f"{what}: {source}: rows of {shape} numbers; expected {_TRANSFORM_LAYOUTS}")


def tilt_deg(T_work_base: F64) -> float:
    """Angle (degrees) between the base's z axis and the working frame's up (+z)."""
    return float(np.rad2deg(np.arccos(np.clip(np.asarray(T_work_base)[2, 2], -1.0, 1.0))))


def rotation_to_z_up(up: str) -> F64:
    """R_work_map (4, 4): the rotation taking the map's ``up`` axis to +z (identity for "z")."""
    if up not in UP_AXES:
        raise ConfigError(f"--up: expected one of {', '.join(UP_AXES)}, got {up!r}")
    u = np.zeros(3)
    u["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
    if up == "z":
        return np.eye(4)
    a = np.eye(3)[0] if abs(u[0]) < 0.5 else np.eye(3)[1]  # any map axis across the up one
    b = np.cross(u, a)
    T = np.eye(4)
    T[:3, :3] = np.stack([a, b, u])  # rows: the working x, y, z axes in map coordinates
    return T


class UpAxis(NamedTuple):
    """The map's up axis and the rotation R_work_map into the z-up working frame."""

    up: str
    R_work_map: F64

    @classmethod
    def of(cls, up: str = "z") -> UpAxis:
        return cls(up, rotation_to_z_up(up))

    @property
    def is_z(self) -> bool:
        return self.up == "z"

    def to_work(self, T_map_x: F64) -> F64:
        """Poses (..., 4, 4) in the map frame -> the working frame."""
        return np.asarray(self.R_work_map @ np.asarray(T_map_x, np.float64))

    def to_map(self, T_work_x: F64) -> F64:
        """Poses (..., 4, 4) in the working frame -> the map frame."""
        return np.asarray(self.R_work_map.T @ np.asarray(T_work_x, np.float64))

    def map_to_work(self, point_map: ColorPointMap) -> ColorPointMap:
        if self.is_z:
            return point_map
        R = self.R_work_map[:3, :3].astype(np.float32)
        return ColorPointMap(point_map.xyz @ R.T, point_map.hsv)

    def covariance_to_map(self, covariance: F64) -> F64:
        """A 6x6 covariance (position, rotation vector) from the working frame into the map's. The
        position block turns with the frame; the rotation block is over the rotation vector in the
        estimate's own frame (rgbd_mcl.mcl.estimation), which a change of world frame leaves as it is."""
        if self.is_z:
            return covariance
        J = np.eye(6)
        J[:3, :3] = self.R_work_map[:3, :3].T
        return np.asarray(J @ covariance @ J.T)
