"""Input checks before a run: what a map or recording from another tool most often gets wrong (colour,
units, a start pose or depth scale that puts the first frame off the map, odometry that misses frames)."""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.spatial import cKDTree

from rgbd_mcl._types import F32, F64
from rgbd_mcl.datasets.base import Dataset
from rgbd_mcl.errors import ConfigError, DatasetError, MapFormatError
from rgbd_mcl.evaluation import associate
from rgbd_mcl.geometry import transform_points
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.trajectory import Trajectory

#: A map wider than this (metres) is almost surely in millimetres.
MAX_MAP_EXTENT_M = 1000.0
#: Distance (m) within which a first-frame point counts as lying on the map.
OVERLAP_RADIUS = 0.10
#: Below this fraction of first-frame points on the map, localize refuses to start; below the other, warns.
OVERLAP_ERROR_FRACTION = 0.05
OVERLAP_WARN_FRACTION = 0.25
class LocalizationWarning(UserWarning):
    """An input looks doubtful (little overlap, frames without enough points) but the run goes on."""


def check_map(point_map: ColorPointMap, use_color: bool = True) -> None:
    """Raise MapFormatError for an empty map, one in millimetres, or (with ``use_color``) one without
    colour (every point the same colour, as read_map(allow_no_color=True) gives)."""
    if len(point_map) == 0:
        raise MapFormatError("map is empty: expected at least one point")
    lo, hi = point_map.bounds
    extent = float(np.max(hi - lo))
    if extent > MAX_MAP_EXTENT_M:
        raise MapFormatError(
            f"map spans {extent:.4g} m, more than {MAX_MAP_EXTENT_M:g} m: it is probably in millimetres; "
            "scale its coordinates by 0.001 to metres"
        )
    if use_color and len(point_map) > 1 and float(np.ptp(point_map.hsv, axis=0).max()) == 0.0:
        raise MapFormatError(
            "map has no colour (every point has the same colour); localize without colour "
            "(SensorModel(use_color=False), --no-color) or give a coloured map"
        )


def overlap_fraction(
    point_map: ColorPointMap, points_world: F64 | F32, radius: float = OVERLAP_RADIUS
) -> float:
    """Share of ``points_world`` (m, 3) lying within ``radius`` metres of a map point."""
    pts = np.asarray(points_world, np.float64)
    if len(pts) == 0:
        return 0.0
    lo, hi = pts.min(axis=0) - radius, pts.max(axis=0) + radius
    near = np.all((point_map.xyz >= lo) & (point_map.xyz <= hi), axis=1)  # a KD-tree over the crop only
    if not near.any():
        return 0.0
    dist, _ = cKDTree(point_map.xyz[near]).query(pts, k=1, distance_upper_bound=radius)
    return float(np.mean(np.isfinite(dist)))


#: Depth-unit mix-ups depth_scale_hint tries: TUM's 5000 per metre against millimetres, and metres
#: against millimetres.
DEPTH_SCALE_FACTORS = (5.0, 0.2, 1000.0, 0.001)


def depth_scale_hint(
    point_map: ColorPointMap, T_world_camera: F64, points_camera: F64, overlap: float
) -> str:
    """A sentence naming the depth-unit mix-up that would make a frame overlap the map, when its
    overlap is low and one of DEPTH_SCALE_FACTORS makes it clearly better; else ""."""
    if overlap >= OVERLAP_WARN_FRACTION or len(points_camera) == 0:
        return ""
    scored = [(overlap_fraction(point_map, transform_points(T_world_camera, f * points_camera)), f)
              for f in DEPTH_SCALE_FACTORS]
    best, factor = max(scored)
    if best < OVERLAP_WARN_FRACTION or best < 2.0 * overlap:
        return ""
    return (f"with its depths times {factor:g} it would overlap {100 * best:.0f}%: the depth scale looks "
            "wrong (TUM PNGs hold 5000 units per metre, millimetre PNGs 1000; --depth-scale)")


def check_overlap(fraction: float, what: str = "the first frame", hint: str = "") -> None:
    """Raise ConfigError when a frame barely touches the map at its initial pose; warn when it is low.
    ``hint`` (depth_scale_hint) replaces the generic advice when it knows better."""
    advice = hint or (
        "check the initial pose, that map and dataset share one world frame, the map's units and "
        "the depth scale"
    )
    if fraction < OVERLAP_ERROR_FRACTION:
        raise ConfigError(
            f"map does not overlap {what}: only {100 * fraction:.1f}% of its points lie within "
            f"{100 * OVERLAP_RADIUS:.0f} cm of the map at the initial pose; {advice}"
        )
    if fraction < OVERLAP_WARN_FRACTION:
        warnings.warn(
            f"{what} overlaps the map little: {100 * fraction:.1f}% of its points lie within "
            f"{100 * OVERLAP_RADIUS:.0f} cm of the map at the initial pose; {advice}",
            LocalizationWarning,
            stacklevel=3,
        )


# -------------------------------------------------------------------------------------------- odometry


def odometry_at_frames(odometry: Trajectory, timestamps: F64, max_dt: float = 0.02) -> F64:
    """T_odom_base (n, 4, 4) of each frame: the odometry pose nearest in time, within ``max_dt`` seconds."""
    i_frame, i_odom = associate(timestamps, odometry.timestamps, max_dt)
    if len(i_frame) < len(timestamps):
        missing = np.setdiff1d(np.arange(len(timestamps)), i_frame)
        t = float(timestamps[missing[0]])
        nearest = float(np.min(np.abs(odometry.timestamps - t))) if len(odometry) else math.inf
        raise DatasetError(
            f"odometry covers {len(i_frame)} of {len(timestamps)} frames; frame {missing[0]} at t={t:.6f} s "
            f"has no pose within {max_dt} s (the nearest is {nearest:.3g} s away: a gap, or odometry that "
            "starts late or ends early); expected a pose near every frame"
        )
    out = np.empty((len(timestamps), 4, 4))
    out[i_frame] = odometry.poses[i_odom]
    return out


def groundtruth_rows(dataset: Dataset) -> F64 | None:
    gt = dataset.groundtruth()
    if gt is None:
        return None
    gt = np.asarray(gt, np.float64)
    if gt.shape != (len(dataset), 4, 4):
        raise DatasetError(
            f"{dataset.name}: ground truth has shape {gt.shape}, expected ({len(dataset)}, 4, 4)"
        )
    return gt


