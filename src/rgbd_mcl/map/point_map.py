"""The paper's map M = {(x, y, z, h, s, v)}: coloured 3D points."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rgbd_mcl._types import F32, F64, U8
from rgbd_mcl.color import hsv_from_rgb, mean_hsv, rgb_from_hsv, uint8_from_unit
from rgbd_mcl.errors import MapFormatError


@dataclass(frozen=True)
class ColorPointMap:
    """N coloured points: ``xyz`` (n, 3) float32 metres, ``hsv`` (n, 3) float32 in [0, 1]."""

    xyz: F32
    hsv: F32

    def __post_init__(self) -> None:
        xyz = np.ascontiguousarray(self.xyz, dtype=np.float32)
        hsv = np.ascontiguousarray(self.hsv, dtype=np.float32)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise MapFormatError(f"map xyz: expected shape (n, 3), got {xyz.shape}")
        if hsv.shape != xyz.shape:
            raise MapFormatError(f"map hsv: expected shape {xyz.shape} to match xyz, got {hsv.shape}")
        if not np.isfinite(xyz).all():
            raise MapFormatError("map xyz: expected finite coordinates, found NaN or inf")
        object.__setattr__(self, "xyz", xyz)
        object.__setattr__(self, "hsv", hsv)

    @classmethod
    def from_rgb(cls, xyz: F32 | F64, rgb: U8 | F32 | F64) -> ColorPointMap:
        """Map from positions and RGB colours (uint8 in [0, 255] or floats in [0, 1])."""
        return cls(np.asarray(xyz, np.float32), hsv_from_rgb(rgb))

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    @property
    def rgb(self) -> U8:
        """Colours as uint8 RGB (n, 3), for writing files and plotting."""
        return uint8_from_unit(rgb_from_hsv(self.hsv))

    @property
    def bounds(self) -> tuple[F32, F32]:
        """Axis-aligned bounding box (min xyz, max xyz); raises on an empty map."""
        if len(self) == 0:
            raise MapFormatError("map is empty: expected at least one point")
        # column by column: numpy's axis-0 reduction of an (n, 3) array is 14x slower (0.37 s at 10^7 points)
        columns = [self.xyz[:, i] for i in range(3)]
        return np.array([c.min() for c in columns]), np.array([c.max() for c in columns])

    @property
    def nbytes(self) -> int:
        return int(self.xyz.nbytes + self.hsv.nbytes)

    def voxel_downsample(self, voxel: float) -> ColorPointMap:
        """One point per occupied voxel of edge ``voxel`` metres: mean position, circular-mean colour."""
        return ColorPointMap(*voxel_downsample(self.xyz, self.hsv, voxel))

    def subset(self, mask_or_indices: np.ndarray) -> ColorPointMap:
        return ColorPointMap(self.xyz[mask_or_indices], self.hsv[mask_or_indices])

    @staticmethod
    def concatenate(maps: list[ColorPointMap]) -> ColorPointMap:
        if not maps:
            return ColorPointMap(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32))
        return ColorPointMap(np.concatenate([m.xyz for m in maps]), np.concatenate([m.hsv for m in maps]))


def voxel_downsample(xyz: F32 | F64, hsv: F32 | F64, voxel: float) -> tuple[F32, F32]:
    """Average points and colours per voxel; returns (xyz, hsv) of the occupied voxels, in key order."""
    if not voxel > 0:
        raise ValueError(f"voxel: expected a positive size in metres, got {voxel}")
    xyz = np.asarray(xyz, np.float64)
    if len(xyz) == 0:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)
    scaled = np.floor(xyz / voxel)
    if not np.all(np.abs(scaled) < 2**62):  # beyond int64, the cast below would wrap without a word
        raise ValueError(f"voxel: {voxel} m is too small for coordinates of up to {np.abs(xyz).max():.3g} m")
    cells = scaled.astype(np.int64)
    cells -= cells.min(axis=0)
    dims = cells.max(axis=0) + 1
    if np.prod(dims.astype(float)) < 2**62:
        keys = np.ravel_multi_index(cells.T, dims)
        _, groups = np.unique(keys, return_inverse=True)
    else:
        _, groups = np.unique(cells, axis=0, return_inverse=True)
    groups = groups.ravel()
    n = int(groups.max()) + 1
    counts = np.bincount(groups, minlength=n)[:, None]
    out_xyz = np.stack([np.bincount(groups, xyz[:, i], n) for i in range(3)], axis=1) / counts
    return out_xyz.astype(np.float32), mean_hsv(hsv, groups, n)
