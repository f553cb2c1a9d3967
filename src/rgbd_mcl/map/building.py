"""Map building: back-project posed RGBD frames into the world and voxel-average them into a map.

Frames are folded in one at a time into per-voxel sums (count, position, saturation-weighted hue vector,
saturation, value), so memory grows with the number of occupied voxels, not with the number of frames.
The result equals ``ColorPointMap.voxel_downsample`` of the union of all frames' points, up to floating
point summation order.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from rgbd_mcl._types import F32, F64, I64
from rgbd_mcl.camera import Intrinsics, RGBDFrame, backproject_image
from rgbd_mcl.color import hsv_from_rgb
from rgbd_mcl.errors import ConfigError, DatasetError
from rgbd_mcl.map.point_map import ColorPointMap

# voxel keys pack (cx, cy, cz) + _BIAS into 21 bits each; packed keys sort like the cells lexicographically
_BITS = 21
_BIAS = 1 << (_BITS - 1)
_N_SUMS = 7  # x, y, z, s cos(2 pi h), s sin(2 pi h), s, v (the count is kept apart, as an integer)


class VoxelAccumulator:
    """Running per-voxel sums over batches of coloured points.

    ``max_pending`` bounds how many reduced rows wait before they are merged into the running sums;
    merging sorts, so merging every batch would cost O(frames x voxels).
    """

    def __init__(self, voxel: float, max_pending: int = 2_000_000) -> None:
        if not voxel > 0:
            raise ConfigError(f"voxel: expected a positive size in metres, got {voxel}")
        self.voxel = float(voxel)
        self.max_pending = int(max_pending)
        self._keys = np.zeros(0, np.int64)
        self._count = np.zeros(0, np.int64)
        self._sums = np.zeros((0, _N_SUMS), np.float64)
        self._pending: list[tuple[I64, I64, F64]] = []
        self._n_pending = 0
        self.n_points = 0

    def _pack(self, xyz: F64) -> I64:
        cells = np.floor(xyz / self.voxel).astype(np.int64)
        if cells.size and (cells.min() < -_BIAS or cells.max() >= _BIAS):
            raise ConfigError(
                f"map: points span more than {_BIAS * self.voxel:.0f} m from the origin at voxel {self.voxel}"
            )
        c = cells + _BIAS
        return (c[:, 0] << (2 * _BITS)) | (c[:, 1] << _BITS) | c[:, 2]

    @staticmethod
    def _reduce(keys: I64, count: I64, sums: F64) -> tuple[I64, I64, F64]:
        uniq, inv = np.unique(keys, return_inverse=True)
        inv = inv.ravel()
        n = len(uniq)
        out: F64 = np.stack([np.bincount(inv, sums[:, j], n) for j in range(sums.shape[1])], axis=1).astype(
            np.float64, copy=False
        )
        return uniq, np.bincount(inv, count, n).astype(np.int64), out

    def add(self, xyz: F32 | F64, hsv: F32) -> None:
        """Fold in points (m, 3) metres (cast to float32 first, as a ColorPointMap stores them) with their
        HSV colours (m, 3)."""
        xyz64 = np.asarray(xyz, np.float32).astype(np.float64)
        hsv64 = np.asarray(hsv, np.float32).astype(np.float64)
        if xyz64.ndim != 2 or xyz64.shape[1] != 3 or hsv64.shape != xyz64.shape:
            raise ConfigError(
                f"points: expected xyz and hsv of shape (m, 3), got {xyz64.shape} and {hsv64.shape}"
            )
        if not len(xyz64):
            return
        angle = 2.0 * np.pi * hsv64[:, 0]
        sums = np.column_stack(
            [xyz64, hsv64[:, 1] * np.cos(angle), hsv64[:, 1] * np.sin(angle), hsv64[:, 1], hsv64[:, 2]]
        )
        batch = self._reduce(self._pack(xyz64), np.ones(len(xyz64), np.int64), sums)
        self._pending.append(batch)
        self._n_pending += len(batch[0])
        self.n_points += len(xyz64)
        if self._n_pending > self.max_pending:
            self._merge()

    def _merge(self) -> None:
        if not self._pending:
            return
        keys = np.concatenate([self._keys] + [p[0] for p in self._pending])
        count = np.concatenate([self._count] + [p[1] for p in self._pending])
        sums = np.concatenate([self._sums] + [p[2] for p in self._pending])
        self._keys, self._count, self._sums = self._reduce(keys, count, sums)
        self._pending, self._n_pending = [], 0

    def __len__(self) -> int:
        """Occupied voxels so far."""
        self._merge()
        return len(self._keys)

    def result(self, min_count: int = 1) -> ColorPointMap:
        """The map: one point per voxel (mean position, circular-mean colour), voxels in lexicographic
        cell order, like ``ColorPointMap.voxel_downsample``. Voxels hit by fewer than ``min_count``
        points are dropped (with 1, none is): stray noisy readings rarely hit the same voxel twice."""
        self._merge()
        keep = self._count >= min_count
        n = self._count[keep, None].astype(np.float64)
        if not len(n):
            return ColorPointMap.concatenate([])
        sums = self._sums[keep]
        hsv = np.empty((len(n), 3), np.float32)
        hsv[:, 0] = (np.arctan2(sums[:, 4], sums[:, 3]) / (2.0 * np.pi)) % 1.0
        hsv[:, 1] = sums[:, 5] / n[:, 0]
        hsv[:, 2] = sums[:, 6] / n[:, 0]
        return ColorPointMap((sums[:, :3] / n).astype(np.float32), hsv)


def frame_points(
    frame: RGBDFrame,
    T_world_camera: F64,
    intrinsics: Intrinsics,
    stride: int = 1,
    max_depth: float | None = None,
) -> tuple[F32, F32]:
    """World points (m, 3) float32 and their HSV (m, 3) of every ``stride``-th valid pixel of a frame
    whose camera is at ``T_world_camera`` (optical frame); readings beyond ``max_depth`` are dropped."""
    intrinsics.check_image(frame.rgb.shape, "rgb")
    pts, v, u = backproject_image(frame.depth, intrinsics, stride)
    if max_depth is not None:
        near = pts[:, 2] <= max_depth
        pts, v, u = pts[near], v[near], u[near]
    T = np.asarray(T_world_camera, float)
    # a contiguous R^T keeps the product on the fast BLAS path (a transposed view is far slower)
    world = (pts.astype(np.float64) @ np.ascontiguousarray(T[:3, :3].T) + T[:3, 3]).astype(np.float32)
    return world, hsv_from_rgb(frame.rgb[v, u])


def build_map(
    frames: Iterable[RGBDFrame],
    T_world_camera: Iterable[F64],
    intrinsics: Intrinsics,
    voxel: float = 0.02,
    stride: int = 1,
    max_depth: float | None = None,
    min_count: int = 1,
) -> ColorPointMap:
    """A voxel-averaged coloured map from frames and their camera poses T_world_camera (4, 4) each
    (optical frame), consumed lazily, one frame at a time. ``min_count``: see VoxelAccumulator.result."""
    acc = VoxelAccumulator(voxel)
    try:
        for frame, T in zip(frames, T_world_camera, strict=True):
            acc.add(*frame_points(frame, T, intrinsics, stride, max_depth))
    except ValueError as error:
        if "zip()" in str(error):
            raise DatasetError("map building: expected one camera pose per frame") from error
        raise
    return acc.result(min_count)
