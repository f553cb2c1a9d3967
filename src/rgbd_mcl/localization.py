"""Localize a recorded dataset in a coloured point map: the library function behind ``rgbd-mcl localize``.

``localize`` turns each frame into an Observation (a random subset of its valid pixels, back-projected,
with HSV colour), pairs it with the odometry pose of that frame, and runs the particle filter over the
sequence with rgbd_mcl.runner.run. Before it starts it checks the inputs a map from another tool most
often gets wrong: colour, units (millimetres) and whether the map overlaps the first frame at the
initial pose. ``build_map_from_dataset`` makes a map from a dataset with ground truth.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from rgbd_mcl._types import F32, F64, Bool
from rgbd_mcl.camera import Intrinsics, backproject
from rgbd_mcl.color import hsv_from_rgb
from rgbd_mcl.datasets.base import Dataset, RGBDFrame
from rgbd_mcl.errors import ConfigError, DatasetError, MapFormatError
from rgbd_mcl.evaluation import associate, ate
from rgbd_mcl.filter import FilterConfig, MonteCarloLocalizer
from rgbd_mcl.geometry import invert, transform_points
from rgbd_mcl.map.building import build_map
from rgbd_mcl.map.free_space import FreeSpace
from rgbd_mcl.map.index import build_index
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.motion_model import MotionNoise
from rgbd_mcl.parallel import Executor, SerialExecutor
from rgbd_mcl.runner import Record, Step, accuracy_summary, run, timing_summary
from rgbd_mcl.sensor_model import Observation, SensorModel
from rgbd_mcl.trajectory import Trajectory

#: A map wider than this (metres) is almost surely in millimetres.
MAX_MAP_EXTENT_M = 1000.0
#: Distance (m) within which a first-frame point counts as lying on the map.
OVERLAP_RADIUS = 0.10
#: Below this fraction of first-frame points on the map, localize refuses to start; below the other, warns.
OVERLAP_ERROR_FRACTION = 0.05
OVERLAP_WARN_FRACTION = 0.25
_OBSERVATION_STREAM = 0x0B5


class LocalizationWarning(UserWarning):
    """An input looks doubtful (little overlap, frames without enough points) but the run goes on."""


@dataclass(frozen=True)
class LocalizationResult:
    """``records`` per frame; ``trajectory`` the estimates T_world_base; ``summary`` JSON-able figures."""

    records: list[Record]
    trajectory: Trajectory
    summary: dict[str, Any]


# ------------------------------------------------------------------------------------------ configuration


def filter_config_from_dict(data: Mapping[str, Any]) -> FilterConfig:
    """A FilterConfig from plain values, as the ``config`` of a run's summary.json holds them: the
    FilterConfig fields, with ``motion`` and ``sensor`` as dicts of MotionNoise and SensorModel fields.
    Missing fields keep their defaults; unknown ones are errors."""
    values = dict(data)
    nested = {"motion": MotionNoise, "sensor": SensorModel}
    for key, cls in nested.items():
        if key in values and isinstance(values[key], Mapping):
            values[key] = _dataclass_from(cls, values[key], key)
    if "regeneration_sigma" in values:
        values["regeneration_sigma"] = tuple(float(v) for v in values["regeneration_sigma"])
    config: FilterConfig = _dataclass_from(FilterConfig, values, "filter config")
    return config


def _dataclass_from(cls: Any, values: Mapping[str, Any], what: str) -> Any:
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ConfigError(
            f"{what}: unknown field(s) {', '.join(unknown)}; expected some of {', '.join(sorted(names))}"
        )
    try:
        return cls(**values)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{what}: {e}") from e


# ------------------------------------------------------------------------------------------ observations


def sample_observation(
    frame: RGBDFrame,
    intrinsics: Intrinsics,
    n: int,
    rng: np.random.Generator,
    *,
    oversample: float = 4.0,
    max_depth: float | None = None,
) -> Observation:
    """Up to ``n`` random valid pixels of ``frame`` as camera-frame points (m, 3) with HSV colours.

    Only ``oversample * n`` random pixels are looked at, not the whole image; when too few of them are
    valid (a mostly empty depth image) every valid pixel is considered instead.
    """
    depth = frame.depth
    intrinsics.check_image(depth.shape, "depth")
    intrinsics.check_image(frame.rgb.shape, "rgb")
    size = depth.size
    far = math.inf if max_depth is None else max_depth
    flat = depth.reshape(-1)
    cand = rng.choice(size, size=min(size, math.ceil(oversample * n)), replace=False)
    z = flat[cand]
    pick = cand[np.isfinite(z) & (z > 0) & (z <= far)]
    if len(pick) < n and len(cand) < size:
        valid = np.flatnonzero(np.isfinite(flat) & (flat > 0) & (flat <= far))
        pick = valid if len(valid) <= n else rng.choice(valid, size=n, replace=False)
    pick = pick[:n]
    v, u = np.divmod(pick, intrinsics.width)
    points = backproject(u, v, flat[pick], intrinsics)
    return Observation(points, hsv_from_rgb(frame.rgb[v, u]))


# ------------------------------------------------------------------------------------------- map checks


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


def _groundtruth_rows(dataset: Dataset) -> F64 | None:
    gt = dataset.groundtruth()
    if gt is None:
        return None
    gt = np.asarray(gt, np.float64)
    if gt.shape != (len(dataset), 4, 4):
        raise DatasetError(
            f"{dataset.name}: ground truth has shape {gt.shape}, expected ({len(dataset)}, 4, 4)"
        )
    return gt


# ------------------------------------------------------------------------------------------------ runs


def localize(
    dataset: Dataset,
    point_map: ColorPointMap,
    *,
    config: FilterConfig | None = None,
    odometry: Trajectory | None = None,
    initial_pose: F64 | None = None,
    init_sigma: Sequence[float] | None = None,
    index: str = "grid",
    executor: Executor | None = None,
    min_points: int | None = None,
    oversample: float = 4.0,
    max_depth: float | None = None,
    odometry_max_dt: float = 0.02,
    on_record: Callable[[Record, Step], Any] | None = None,
) -> LocalizationResult:
    """Run the filter over every frame of ``dataset`` in ``point_map``.

    ``odometry``: T_odom_base poses matched to frames by timestamp (default: the dataset's own).
    ``initial_pose``: T_world_base (4, 4) to track from, with Gaussian ``init_sigma`` per state row
    (filter default if None); None means global localization over the map's free floor (planar state,
    z-up map). Frames with fewer than ``min_points`` valid pixels (default: a tenth of
    ``config.points``) only predict. ``on_record(record, step)`` sees each iteration as it happens.
    """
    config = config or FilterConfig()
    executor = executor or SerialExecutor()
    min_points = max(1, config.points // 10) if min_points is None else int(min_points)
    check_map(point_map, config.sensor.use_color)
    n = len(dataset)
    if n == 0:
        raise DatasetError(f"{dataset.name}: dataset has no frames")
    timestamps = np.asarray(dataset.timestamps(), np.float64)
    if odometry is None:
        own = dataset.odometry()
        if own is None:
            raise DatasetError(
                f"{dataset.name}: dataset has no odometry; pass one (rgbd-mcl odometry simulate GROUNDTRUTH "
                "makes one from ground truth)"
            )
        T_odom = np.asarray(own, np.float64)
        if T_odom.shape != (n, 4, 4):
            raise DatasetError(f"{dataset.name}: odometry has shape {T_odom.shape}, expected ({n}, 4, 4)")
    else:
        T_odom = odometry_at_frames(odometry, timestamps, odometry_max_dt)
    gt = _groundtruth_rows(dataset)
    T_base_camera = np.asarray(dataset.T_base_camera, np.float64)

    # the first frame is read once: checked against the map here, then localized like the others
    frames: Iterator[RGBDFrame] = iter(dataset.frames())
    first = next(frames, None)
    if first is None:
        raise DatasetError(f"{dataset.name}: dataset yielded no frames")
    overlap: float | None = None
    sigma = None if init_sigma is None else np.asarray(init_sigma, np.float64)
    if initial_pose is not None:
        T_init = np.asarray(initial_pose, np.float64)
        if T_init.shape != (4, 4) or not np.isfinite(T_init).all():
            raise ConfigError(f"initial pose: expected a finite (4, 4) transform, got shape {T_init.shape}")
        if sigma is not None and sigma.shape != (config.dim,):
            raise ConfigError(
                f"init_sigma: expected {config.dim} values for the {config.state} state, got {sigma.size}"
            )
        probe = sample_observation(
            first, dataset.intrinsics, 2000, np.random.default_rng([config.seed, 1]), max_depth=max_depth
        )
        if len(probe) >= min_points:
            T_world_camera = T_init @ T_base_camera
            points = probe.points.astype(np.float64)
            overlap = overlap_fraction(point_map, transform_points(T_world_camera, points))
            hint = depth_scale_hint(point_map, T_world_camera, points, overlap)
            check_overlap(overlap, hint=hint)

    t0 = time.perf_counter()
    nbr_index = build_index(index, point_map, config.sensor.radius)
    index_s = time.perf_counter() - t0
    localizer = MonteCarloLocalizer(nbr_index, T_base_camera, config, executor)
    if initial_pose is not None:
        localizer.init_tracking(T_init, sigma)
    else:
        localizer.init_global(FreeSpace.from_map(point_map))

    skipped: list[int] = []

    def steps() -> Iterator[Step]:
        for i, frame in enumerate(itertools.chain([first], frames)):
            if i >= n:
                raise DatasetError(f"{dataset.name}: yielded more frames than its length {n}")
            rng = np.random.default_rng([config.seed, i, _OBSERVATION_STREAM])
            sampled = sample_observation(
                frame, dataset.intrinsics, config.points, rng, oversample=oversample, max_depth=max_depth
            )
            obs: Observation | None = sampled
            if len(sampled) < min_points:
                skipped.append(i)
                obs = None  # too few points to weigh particles by: predict only
            truth = gt[i] if gt is not None and np.isfinite(gt[i]).all() else None
            yield Step(float(timestamps[i]), T_odom[i], obs, truth)

    t0 = time.perf_counter()
    records = run(localizer, steps(), on_record)
    wall_s = time.perf_counter() - t0
    if len(records) != n:
        raise DatasetError(f"{dataset.name}: yielded {len(records)} frames, expected {n}")
    if skipped:
        warnings.warn(
            f"{len(skipped)} of {n} frames had fewer than {min_points} valid points and only "
            f"predicted (first: frame {skipped[0]})",
            LocalizationWarning,
            stacklevel=2,
        )
    trajectory = Trajectory(
        np.array([r.timestamp for r in records]), np.stack([r.T_world_base for r in records])
    )
    summary: dict[str, Any] = {
        "dataset": dataset.name,
        "frames": n,
        "predict_only_frames": len(skipped),
        "first_frame_overlap": overlap,
        "mode": "tracking" if initial_pose is not None else "global",
        **accuracy_summary(records),
        **_rotation_summary(trajectory, gt),
        **_odometry_summary(T_odom, initial_pose, gt, config.state == "planar"),
        **timing_summary(records),
        "wall_s": wall_s,
        "index": {"name": index, "build_s": index_s, "map_points": len(point_map)},
        "executor": {"name": executor.name, "threads": executor.threads},
        "config": dataclasses.asdict(config),
    }
    return LocalizationResult(records, trajectory, summary)


def _rotation_summary(trajectory: Trajectory, gt: F64 | None) -> dict[str, float]:
    """Full-rotation error RMS (degrees) against the frames with ground truth (evaluation.ate)."""
    if gt is None:
        return {}
    ok: Bool = np.asarray(np.isfinite(gt).all(axis=(1, 2)))
    if not ok.any():
        return {}
    result = ate(trajectory.subset(ok), Trajectory(trajectory.timestamps[ok], gt[ok]), max_dt=None)
    return {"rot_rmse_deg": result.rot_rmse_deg}


def _odometry_summary(
    T_odom: F64, initial_pose: F64 | None, gt: F64 | None, planar: bool
) -> dict[str, float]:
    """RMS position error (in the plane for the planar state, as the filter's) of dead reckoning, odometry
    chained from the initial pose: the drift the filter had to remove."""
    if gt is None or initial_pose is None:
        return {}
    ok: Bool = np.asarray(np.isfinite(gt).all(axis=(1, 2)))
    if not ok.any():
        return {}
    T_world_odom = np.asarray(initial_pose, np.float64) @ invert(T_odom[0])
    dead_reckoning = T_world_odom @ T_odom[ok]
    d = (dead_reckoning[:, :3, 3] - gt[ok, :3, 3])[:, : 2 if planar else 3]
    return {"odometry_ate_rmse_m": float(np.sqrt(np.mean(np.sum(d**2, axis=1))))}


# --------------------------------------------------------------------------------------------- mapping


def build_map_from_dataset(
    dataset: Dataset,
    voxel: float = 0.02,
    stride: int = 1,
    *,
    max_depth: float | None = None,
    min_count: int = 1,
) -> ColorPointMap:
    """A coloured map from a dataset's frames posed by its ground truth (T_world_base @ T_base_camera),
    voxel-averaged at ``voxel`` metres from every ``stride``-th pixel; frames without ground truth are
    skipped. See rgbd_mcl.map.building.build_map."""
    gt = _groundtruth_rows(dataset)
    if gt is None:
        raise DatasetError(f"{dataset.name}: map building needs ground-truth poses; the dataset has none")
    if stride < 1:
        raise ConfigError(f"stride: expected a whole number of pixels >= 1, got {stride}")
    ok: Bool = np.asarray(np.isfinite(gt).all(axis=(1, 2)))
    if not ok.any():
        raise DatasetError(f"{dataset.name}: no frame has a ground-truth pose")
    T_world_camera = gt @ np.asarray(dataset.T_base_camera, np.float64)
    kept = (frame for frame, keep in zip(dataset.frames(), ok, strict=False) if keep)
    return build_map(kept, T_world_camera[ok], dataset.intrinsics, voxel, stride, max_depth, min_count)
