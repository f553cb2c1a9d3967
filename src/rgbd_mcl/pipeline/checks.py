"""Input checks before a run: what a map or recording from another tool most often gets wrong (colour,
units, a start pose or depth scale that puts the first frame off the map, odometry that misses frames)."""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.spatial import cKDTree

from rgbd_mcl._types import F32, F64
from rgbd_mcl.camera import PLAUSIBLE_MEDIAN_DEPTH, Intrinsics
from rgbd_mcl.datasets.base import Dataset
from rgbd_mcl.errors import ConfigError, DatasetError, MapFormatError
from rgbd_mcl.geometry import transform_points
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.trajectory import POSE_MAX_GAP_S, POSE_TOLERANCE_S, Trajectory

#: A map wider than this (metres) is almost surely in millimetres.
MAX_MAP_EXTENT_M = 1000.0
#: How far (m) outside the map's bounding box a start pose may lie: a robot at the edge of what was
#: mapped, not one in another frame or unit.
POSE_MAP_MARGIN_M = 2.0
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
    if use_color and len(point_map) > 1 and max(float(np.ptp(point_map.hsv[:, i])) for i in range(3)) == 0.0:
        raise MapFormatError(
            "map has no colour (every point has the same colour); localize without colour "
            "(SensorModel(use_color=False), --no-color) or give a coloured map"
        )


def check_points(points: int, intrinsics: Intrinsics) -> None:
    """Raise ConfigError when a frame cannot give ``points`` points: more than its pixels, every frame
    would only predict (a tenth of them is the least a correction takes)."""
    pixels = intrinsics.width * intrinsics.height
    if points > pixels:
        raise ConfigError(f"points: {points:,} per frame, more than the {pixels:,} pixels of the dataset's "
                          f"{intrinsics.width}x{intrinsics.height} frames; expected at most that (--points)")


def pose_off_map(T_map_base: F64, point_map: ColorPointMap, margin: float = POSE_MAP_MARGIN_M) -> str | None:
    """Why the position of ``T_map_base`` cannot be on ``point_map`` (more than ``margin`` outside its
    bounding box), or None: a start pose checked where no frame is at hand to measure the overlap."""
    low, high = (b.astype(np.float64) for b in point_map.bounds)
    p = np.asarray(T_map_base, np.float64)[:3, 3]
    off = float(np.max(np.maximum(low - p, p - high)))
    if off <= margin:
        return None
    return (f"position ({', '.join(f'{v:.4g}' for v in p)}) lies {off:.4g} m outside the map's bounds "
            f"({', '.join(f'{v:.2f}' for v in low)} .. {', '.join(f'{v:.2f}' for v in high)}); expected a pose "
            "in the map frame, metres")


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
    overlap is low and one of DEPTH_SCALE_FACTORS makes it clearly better, with depths a camera measures
    (PLAUSIBLE_MEDIAN_DEPTH: a thousandth of 2 m shrinks the frame onto the camera, which may stand near
    any wall); else ""."""
    if overlap >= OVERLAP_WARN_FRACTION or len(points_camera) == 0:
        return ""
    median, (lo, hi) = float(np.median(points_camera[:, 2])), PLAUSIBLE_MEDIAN_DEPTH
    scored = [(overlap_fraction(point_map, transform_points(T_world_camera, f * points_camera)), f)
              for f in DEPTH_SCALE_FACTORS if lo <= f * median <= hi]
    if not scored:
        return ""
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


def odometry_at_frames(odometry: Trajectory, timestamps: F64, tolerance: float = POSE_TOLERANCE_S) -> F64:
    """T_odom_base (n, 4, 4) of each frame (rgbd_mcl.trajectory.poses_at); a frame in a gap is an error."""
    out = odometry.poses_at(timestamps, tolerance)
    missing = np.flatnonzero(np.isnan(out).any(axis=(1, 2)))
    if len(missing):
        t = float(timestamps[missing[0]])
        nearest = float(np.min(np.abs(odometry.timestamps - t))) if len(odometry) else math.inf
        raise DatasetError(
            f"odometry covers {len(timestamps) - len(missing)} of {len(timestamps)} frames; frame {missing[0]} "
            f"at t={t:.6f} s has no pose (the nearest is {nearest:.3g} s away: more than {tolerance} s beyond "
            f"an end, or in a gap over {POSE_MAX_GAP_S} s: odometry that starts late, ends early or drops out); "
            "expected odometry around every frame"
        )
    return out


#: Fastest odometry taken between two frames (m/s), plus a slack for timestamps close together: a robot
#: or a hand-held camera indoors moves a few metres a second, so a faster step is a glitch or a reset.
MAX_ODOMETRY_SPEED_M_S = 20.0
ODOMETRY_JUMP_SLACK_M = 0.5


def check_odometry_steps(T_odom: F64, timestamps: F64, what: str = "odometry") -> None:
    """Raise DatasetError at the first frame whose odometry moved farther since the frame before than
    MAX_ODOMETRY_SPEED_M_S allows (a 1000 m jump in 0.1 s): the filter would carry its particles off the
    map and never come back."""
    steps = np.linalg.norm(np.diff(T_odom[:, :3, 3], axis=0), axis=1)
    dt = np.diff(np.asarray(timestamps, np.float64))
    with np.errstate(invalid="ignore"):
        jumps = np.flatnonzero(~(steps <= MAX_ODOMETRY_SPEED_M_S * dt + ODOMETRY_JUMP_SLACK_M))
    if len(jumps):
        i = int(jumps[0])
        raise DatasetError(
            f"{what}: moves {steps[i]:.4g} m between the frames at t={timestamps[i]:.6f} and "
            f"t={timestamps[i + 1]:.6f} s ({steps[i] / max(dt[i], 1e-9):.3g} m/s); expected a robot's motion, "
            f"at most {MAX_ODOMETRY_SPEED_M_S:g} m/s (a glitch, a reset of the odometry frame, or another unit?)"
        )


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


# ------------------------------------------------------------------------------- frames and agreement

#: Odometry that travels outside these multiples of the ground truth's distance is in another unit or
#: frame (error); outside the narrower band it may still be right (warning).
ODOMETRY_SCALE_ERROR = (0.5, 2.0)
ODOMETRY_SCALE_WARN = (0.8, 1.25)
#: Median cosine between odometry and ground-truth steps (in the base frame) below which they move
#: along different axes: odometry of another frame than the base.
ODOMETRY_DIRECTION_ERROR = 0.5
ODOMETRY_DIRECTION_WARN = 0.8
#: Ground-truth distance (m) of one compared step, and the fewest steps worth judging.
ODOMETRY_STEP_M = 0.1
ODOMETRY_MIN_STEPS = 3
_FRAME_FLAGS = "--base-to-camera, --groundtruth-frame camera|base, --odometry"


def check_planar_start(T_work_base: F64, what: str = "the start pose", max_tilt_deg: float = 10.0) -> None:
    """Raise ConfigError when a planar state's start pose is tilted more than ``max_tilt_deg`` from level
    (its z axis away from up): the planar state would hold it level and drop that tilt. Warn when it lies
    far above the floor plane z = 0, where the planar state puts the base."""
    from rgbd_mcl.frames import tilt_deg

    tilt = tilt_deg(T_work_base)
    if tilt > max_tilt_deg:
        raise ConfigError(
            f"planar state: {what} is tilted {tilt:.0f} deg from level (its z axis is not the map's up); "
            "the planar state keeps the base level on the floor. Use --state 6dof (hand-held camera), "
            "--up AXIS (a map whose world is not z-up) or --base-to-camera (a camera mounted on a base)"
        )
    height = float(T_work_base[2, 3])
    if abs(height) > 0.3:
        warnings.warn(
            f"planar state: {what} is {height:.2f} m from the floor plane z = 0, where the planar state puts "
            "the base; is the pose the camera's (--base-to-camera, --groundtruth-frame)?",
            LocalizationWarning,
            stacklevel=2,
        )


def odometry_agreement(T_odom: F64, gt: F64, step_m: float = ODOMETRY_STEP_M) -> tuple[float, float, int]:
    """(distance ratio odometry / ground truth, median cosine between their steps, steps compared):
    steps of at least ``step_m`` metres of ground truth, each motion expressed in the base frame where it
    starts, so the odometry frame's own orientation does not matter."""
    from rgbd_mcl.geometry import invert

    ok = np.flatnonzero(np.isfinite(gt).all(axis=(1, 2)) & np.isfinite(T_odom).all(axis=(1, 2)))
    d_gt, d_odom, cosines = 0.0, 0.0, []
    i = ok[0] if len(ok) else 0
    for j in ok[1:]:
        t_gt = (invert(gt[i]) @ gt[j])[:3, 3]
        if np.linalg.norm(t_gt) < step_m:
            continue
        t_odom = (invert(T_odom[i]) @ T_odom[j])[:3, 3]
        n_gt, n_odom = float(np.linalg.norm(t_gt)), float(np.linalg.norm(t_odom))
        d_gt += n_gt
        d_odom += n_odom
        cosines.append(float(t_gt @ t_odom) / (n_gt * n_odom) if n_odom > 0 else 0.0)
        i = j
    if not cosines:
        return math.nan, math.nan, 0
    return d_odom / d_gt, float(np.median(cosines)), len(cosines)


def check_odometry_motion(T_odom: F64, gt: F64 | None) -> None:
    """Raise ConfigError when the odometry's motion clearly disagrees with the ground truth's (another
    unit, or the motion of another frame than the base); warn when it disagrees less clearly."""
    if gt is None:
        return
    ratio, cosine, steps = odometry_agreement(T_odom, gt)
    if steps < ODOMETRY_MIN_STEPS:
        return
    what = (f"odometry moves {ratio:.2f}x as far as the ground truth and along directions that agree by "
            f"cos {cosine:.2f} (median of {steps} steps)")
    advice = (f"expected T_odom_base of the same base as the ground truth in metres; check {_FRAME_FLAGS}")
    lo, hi = ODOMETRY_SCALE_ERROR
    if not lo <= ratio <= hi or cosine < ODOMETRY_DIRECTION_ERROR:
        raise ConfigError(f"{what}: {advice}")
    lo, hi = ODOMETRY_SCALE_WARN
    if not lo <= ratio <= hi or cosine < ODOMETRY_DIRECTION_WARN:
        warnings.warn(f"{what}; {advice}", LocalizationWarning, stacklevel=2)


#: Camera travel (m) between the two frames check_depth_agreement compares: a pure rotation would agree
#: at any depth scale, so the frames must be apart.
AGREEMENT_BASELINE_M = (0.25, 0.6)
#: Depths of two frames agree within this fraction of the depth (scale-free, so every factor is judged
#: alike). A factor is named when it makes at least AGREEMENT_LOW agree and AGREEMENT_GAIN more than the
#: given depths do (a floor seen while driving forward agrees half-way at any scale, so a gain, not a
#: level, tells a wrong scale).
AGREEMENT_TOLERANCE = 0.04
AGREEMENT_LOW = 0.5
AGREEMENT_GAIN = 0.3


def projective_agreement(
    depth_a: F32, points_b: F64, T_a_b: F64, intrinsics: Intrinsics, factor: float = 1.0
) -> float:
    """Share of frame b's points (camera b, m, 3), scaled by ``factor`` and moved into camera a by T_a_b,
    whose depth matches frame a's depth image (scaled alike) at the pixel they project to, among those
    landing on a valid pixel. Projective, so a shift along a wall does not pass as agreement."""
    q = transform_points(T_a_b, factor * np.asarray(points_b, np.float64))
    q = q[q[:, 2] > 1e-6]
    u = np.round(intrinsics.fx * q[:, 0] / q[:, 2] + intrinsics.cx).astype(np.int64)
    v = np.round(intrinsics.fy * q[:, 1] / q[:, 2] + intrinsics.cy).astype(np.int64)
    inside = (u >= 0) & (u < depth_a.shape[1]) & (v >= 0) & (v < depth_a.shape[0])
    q, u, v = q[inside], u[inside], v[inside]
    z_a = factor * np.asarray(depth_a, np.float64)[v, u]
    valid = np.isfinite(z_a) & (z_a > 0)
    if not valid.any():
        return 0.0
    return float(np.mean(np.abs(q[valid, 2] - z_a[valid]) <= AGREEMENT_TOLERANCE * z_a[valid]))


def check_depth_agreement(
    depth_a: F32, points_b: F64, T_a_b: F64, intrinsics: Intrinsics, depth_scale: float | None, what: str
) -> None:
    """Raise ConfigError when two frames disagree at their poses and a depth-unit factor
    (DEPTH_SCALE_FACTORS) makes them agree: a map built at the wrong depth scale is shrunk or blown up,
    smeared and sparse, and nothing later says why."""
    base = projective_agreement(depth_a, points_b, T_a_b, intrinsics)
    best, factor = max((projective_agreement(depth_a, points_b, T_a_b, intrinsics, f), f)
                       for f in DEPTH_SCALE_FACTORS)
    if best < AGREEMENT_LOW or best < base + AGREEMENT_GAIN:
        return
    scale = "" if depth_scale is None else f" (--depth-scale {depth_scale / factor:g})"
    raise ConfigError(
        f"{what}: only {100 * base:.0f}% of their depths agree (within {100 * AGREEMENT_TOLERANCE:.0f}%) at "
        f"their ground-truth poses, {100 * best:.0f}% with depths times {factor:g}: the depth scale looks "
        f"wrong{scale}; TUM PNGs hold 5000 units per metre, millimetre PNGs 1000"
    )
