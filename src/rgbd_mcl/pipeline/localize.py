"""Localize a recording (TUM folder, ROS bag, simulated dataset) in a coloured point map: the library
function behind ``rgbd-mcl localize``.

The recording becomes a stream of steps (frame, odometry pose, ground truth). ``prepare`` checks it
before the run (rgbd_mcl.pipeline.checks), so that a caller makes its outputs only for a run that will
start; ``PreparedRun.run`` then runs a Localizer over it with rgbd_mcl.pipeline.run.run.
``build_map_from_dataset`` makes a map from a recording with ground truth.
"""

from __future__ import annotations

import itertools
import time
import warnings
from collections.abc import Callable, Generator, Iterator, Sequence
from contextlib import closing, nullcontext
from dataclasses import dataclass
from typing import Any

import numpy as np

from rgbd_mcl._types import F64, Bool
from rgbd_mcl.camera import RGBDFrame
from rgbd_mcl.datasets.base import Dataset, Step
from rgbd_mcl.errors import ConfigError, DatasetError
from rgbd_mcl.frames import UpAxis
from rgbd_mcl.geometry import invert, transform_points
from rgbd_mcl.map.building import build_map
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.executor import Executor
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.localizer import default_min_points
from rgbd_mcl.mcl.observation import sample_observation
from rgbd_mcl.parallel import make_executor
from rgbd_mcl.pipeline.checks import (
    AGREEMENT_BASELINE_M,
    LocalizationWarning,
    check_depth_agreement,
    check_map,
    check_odometry_motion,
    check_odometry_steps,
    check_overlap,
    check_planar_start,
    check_points,
    depth_scale_hint,
    groundtruth_rows,
    odometry_at_frames,
    overlap_fraction,
)
from rgbd_mcl.pipeline.config import LocalizerConfig, build_localizer
from rgbd_mcl.pipeline.profile import StageProfile, prefetched
from rgbd_mcl.pipeline.run import Record, RunObserver, run
from rgbd_mcl.pipeline.summary import run_summary, trajectory_of
from rgbd_mcl.trajectory import Trajectory


@dataclass(frozen=True)
class LocalizationResult:
    """``records`` per frame; ``trajectory`` the estimates T_map_base; ``summary`` JSON-able figures."""

    records: list[Record]
    trajectory: Trajectory
    summary: dict[str, Any]


def dataset_odometry(dataset: Dataset, odometry: Trajectory | None) -> F64:
    """T_odom_base (n, 4, 4) of every frame: ``odometry`` matched by timestamp, else the dataset's own;
    a step no robot makes is refused (check_odometry_steps)."""
    n = len(dataset)
    timestamps = np.asarray(dataset.timestamps(), np.float64)
    if odometry is not None:
        T_odom = odometry_at_frames(odometry, timestamps)
        check_odometry_steps(T_odom, timestamps, "--odometry")
        return T_odom
    own = dataset.odometry()
    if own is None:
        raise DatasetError(
            f"{dataset.name}: dataset has no odometry; pass one (rgbd-mcl odometry simulate GROUNDTRUTH "
            "makes one from ground truth)"
        )
    T_odom = np.asarray(own, np.float64)
    if T_odom.shape != (n, 4, 4):
        raise DatasetError(f"{dataset.name}: odometry has shape {T_odom.shape}, expected ({n}, 4, 4)")
    check_odometry_steps(T_odom, timestamps, f"{dataset.name}: odometry")
    return T_odom


def dataset_steps(
    dataset: Dataset, frames: Iterator[RGBDFrame], T_odom: F64, gt: F64 | None
) -> Iterator[Step]:
    """The recording as steps, frame i with odometry T_odom[i] and its ground truth where finite."""
    n = len(dataset)
    timestamps = np.asarray(dataset.timestamps(), np.float64)
    count = 0
    for i, frame in enumerate(frames):
        if i >= n:
            raise DatasetError(f"{dataset.name}: yielded more frames than its length {n}")
        truth = gt[i] if gt is not None and np.isfinite(gt[i]).all() else None
        count += 1
        yield Step(float(timestamps[i]), T_odom[i], frame, truth)
    if count != n:
        raise DatasetError(f"{dataset.name}: yielded {count} frames, expected {n}")


def first_frame_overlap(
    point_map: ColorPointMap, dataset: Dataset, first: RGBDFrame, T_map_base: F64, config: FilterConfig,
    min_points: int, max_depth: float | None,
) -> float | None:
    """Share of the first frame's points on the map at the initial pose; raises (or warns) when it is
    too small, naming the depth-scale mix-up when one explains it. None when the frame has too few points."""
    probe = sample_observation(first.depth, first.rgb, dataset.intrinsics, 2000,
                               np.random.default_rng([config.seed, 1]), max_depth=max_depth)
    if len(probe) < min_points:
        return None
    T_map_camera = T_map_base @ dataset.T_base_camera
    points = probe.points.astype(np.float64)
    overlap = overlap_fraction(point_map, transform_points(T_map_camera, points))
    check_overlap(overlap, hint=depth_scale_hint(point_map, T_map_camera, points, overlap))
    return overlap


def _in_loop(frames: Iterator[RGBDFrame]) -> Generator[RGBDFrame, None, None]:
    yield from frames


def checked_start(initial_pose: F64, init_sigma: Sequence[float] | None, config: FilterConfig, axis: UpAxis) -> F64:
    """The start pose T_map_base in the working frame, refused in one line when it or ``init_sigma`` is
    not what ``config``'s state takes."""
    T_init = np.asarray(initial_pose, np.float64)
    if T_init.shape != (4, 4) or not np.isfinite(T_init).all():
        raise ConfigError(f"initial pose: expected a finite (4, 4) transform, got shape {T_init.shape}")
    if init_sigma is not None and np.asarray(init_sigma).shape != (config.dim,):
        raise ConfigError(f"init_sigma: expected {config.dim} values for the {config.state} state, "
                          f"got {np.asarray(init_sigma).size}")
    return axis.to_work(T_init)


def checked_start_pose(config: FilterConfig, T_init: F64 | None, gt: F64 | None) -> None:
    """A planar state's start (or, global, the first ground-truth pose) must stand level."""
    if config.state != "planar":
        return
    if T_init is not None:
        check_planar_start(T_init)
    elif gt is not None and np.isfinite(gt).all(axis=(1, 2)).any():
        check_planar_start(gt[np.isfinite(gt).all(axis=(1, 2))][0], "the first ground-truth pose")


def in_map_frame(axis: UpAxis, record: Record, step: Step) -> tuple[Record, Step]:
    """A record and its step, from the z-up working frame back to the map's own (covariance included)."""
    if axis.is_z:
        return record, step
    est = record.estimate
    T = axis.to_map(record.T_map_base)
    truth = None if step.T_map_base_true is None else axis.to_map(step.T_map_base_true)
    return (record._replace(T_map_base=T, estimate=est._replace(
                T_map_base=T, covariance=axis.covariance_to_map(est.covariance))),
            step._replace(T_map_base_true=truth))


@dataclass(frozen=True)
class PreparedRun:
    """A run whose inputs passed every check that needs no filter (``prepare``): a caller makes its
    outputs (a run folder) only for a run that will start, then calls ``run``."""

    dataset: Dataset
    point_map: ColorPointMap  # in the z-up working frame
    config: LocalizerConfig
    axis: UpAxis
    up: str
    evaluate_frame: str
    T_odom: F64
    groundtruth: F64 | None
    T_init: F64 | None
    init_sigma: Sequence[float] | None
    min_points: int | None
    oversample: float
    overlap: float | None  # the first frame's share on the map at the start pose; None when global

    def run(
        self,
        *,
        executor: Executor | None = None,
        on_record: Callable[[Record, Step], Any] | None = None,
        observers: Sequence[RunObserver] = (),
        prefetch: int = 3,
    ) -> LocalizationResult:
        """The filter over every frame, on ``executor`` (default: one of the config's strategy, closed at
        the end). ``on_record(record, step)`` sees each iteration as it happens, then ``observers`` with the
        localizer. ``prefetch``: frames decoded ahead on a thread of their own while the filter runs (0:
        decoded in the loop); the summary's ``frames_per_s`` and ``stage_ms_median`` say what that bought
        (rgbd_mcl.pipeline.profile)."""
        dataset, config, axis, gt, T_init = self.dataset, self.config, self.axis, self.groundtruth, self.T_init
        n = len(dataset)
        # decoded on a thread of its own, the whole stream there (a bag's reader stays on the thread that opened
        # it); decode is measured there, and without prefetching it is inside the loop's wait
        profile = StageProfile()
        # the caller's executor, or one of the config's strategy that ends with the run
        execution = (closing(make_executor(config.strategy, config.threads)) if executor is None
                     else nullcontext(executor))
        with execution as running, closing(  # closing: the prefetching thread stops whatever ends the run
                prefetched(iter(dataset.frames()), profile, prefetch) if prefetch > 0 else _in_loop(dataset.frames())
        ) as frames:
            t0 = time.perf_counter()
            localizer = build_localizer(config, self.point_map, dataset.intrinsics, dataset.T_base_camera, running,
                                        min_points=self.min_points, oversample=self.oversample)
            index_s = time.perf_counter() - t0
            if T_init is None:
                localizer.initialize_global()
            else:
                sigma = None if self.init_sigma is None else np.asarray(self.init_sigma, np.float64)
                localizer.initialize(T_init, sigma=sigma)
            mapped: list[Record] = []  # the records in the map's own frame, as handed out

            def seen(record: Record, step: Step) -> None:
                record, step = in_map_frame(axis, record, step)
                mapped.append(record)
                if on_record is not None:
                    on_record(record, step)

            T_eval = localizer.T_base_camera if self.evaluate_frame == "camera" else None
            t0 = time.perf_counter()
            records = run(localizer, dataset_steps(dataset, frames, self.T_odom, gt), seen, observers, T_eval,
                          profile)
        wall_s = time.perf_counter() - t0
        summary = run_summary(records, localizer, config=config, source=dataset.name, frames=n,
                              mode="tracking" if T_init is not None else "global", T_odom=self.T_odom,
                              groundtruth=gt, T_map_base_start=T_init, index_build_s=index_s, wall_s=wall_s,
                              T_eval=T_eval)
        summary["first_frame_overlap"] = self.overlap
        summary["frames_per_s"] = len(records) / wall_s if wall_s > 0 else float("inf")
        summary["stage_ms_median"] = profile.medians(records)
        summary["frames_of"] = {"up": self.up, "evaluated": self.evaluate_frame,
                                "T_base_camera": np.round(localizer.T_base_camera, 9).tolist()}
        if summary["predict_only_frames"]:
            first_skipped = next(r.iteration for r in records if r.points == 0)
            warnings.warn(
                f"{summary['predict_only_frames']} of {n} frames had fewer than {localizer.min_points} valid "
                f"points and only predicted (first: frame {first_skipped})",
                LocalizationWarning,
                stacklevel=2,
            )
        return LocalizationResult(mapped, trajectory_of(mapped), summary)


def prepare(
    dataset: Dataset,
    point_map: ColorPointMap,
    *,
    config: LocalizerConfig | None = None,
    odometry: Trajectory | None = None,
    initial_pose: F64 | None = None,
    init_sigma: Sequence[float] | None = None,
    min_points: int | None = None,
    oversample: float = 4.0,
    up: str = "z",
    evaluate_frame: str = "base",
) -> PreparedRun:
    """Every check of a run before its filter exists: the map, the odometry against the frames and the
    ground truth, the start pose, and the first frame (decoded once here) against the map at that pose.
    ``localize`` documents the arguments."""
    config = config or LocalizerConfig()
    if not isinstance(config, LocalizerConfig):
        raise ConfigError(f"config: expected a LocalizerConfig (LocalizerConfig(filter=...) for a filter's), "
                          f"got {type(config).__name__}")
    if evaluate_frame not in ("base", "camera"):
        raise ConfigError(f"evaluate_frame: expected 'base' or 'camera', got {evaluate_frame!r}")
    axis = UpAxis.of(up)
    check_map(point_map, config.filter.sensor.use_color)
    point_map = axis.map_to_work(point_map)
    if len(dataset) == 0:
        raise DatasetError(f"{dataset.name}: dataset has no frames")
    check_points(config.filter.points, dataset.intrinsics)
    T_odom = dataset_odometry(dataset, odometry)
    gt = groundtruth_rows(dataset)
    if gt is not None:
        gt = axis.to_work(gt)
        check_odometry_motion(T_odom, gt)
    T_init = None if initial_pose is None else checked_start(initial_pose, init_sigma, config.filter, axis)
    checked_start_pose(config.filter, T_init, gt)
    overlap = None
    if T_init is not None:
        with closing(iter(dataset.frames())) as frames:
            first = next(frames, None)
        if first is None:
            raise DatasetError(f"{dataset.name}: dataset yielded no frames")
        least = default_min_points(config.filter.points) if min_points is None else min_points
        overlap = first_frame_overlap(point_map, dataset, first, T_init, config.filter, least, config.max_depth)
    return PreparedRun(dataset, point_map, config, axis, up, evaluate_frame, T_odom, gt, T_init, init_sigma,
                       min_points, oversample, overlap)


def localize(
    dataset: Dataset,
    point_map: ColorPointMap,
    *,
    config: LocalizerConfig | None = None,
    odometry: Trajectory | None = None,
    initial_pose: F64 | None = None,
    init_sigma: Sequence[float] | None = None,
    executor: Executor | None = None,
    min_points: int | None = None,
    oversample: float = 4.0,
    on_record: Callable[[Record, Step], Any] | None = None,
    observers: Sequence[RunObserver] = (),
    up: str = "z",
    evaluate_frame: str = "base",
    prefetch: int = 3,
) -> LocalizationResult:
    """Run the filter over every frame of ``dataset`` in ``point_map`` as ``config`` says (filter, index,
    depth limit, recovery), on ``executor`` (default: one of ``config``'s strategy, closed at the end):
    ``prepare`` then ``PreparedRun.run``.

    ``odometry``: T_odom_base poses matched to frames by timestamp (default: the dataset's own).
    ``initial_pose``: T_map_base (4, 4) to track from, with Gaussian ``init_sigma`` per tangent row
    (filter default if None); None means global localization over the map's free floor (a 6-DOF state is
    a ground robot's, base level on the floor). Frames with fewer than ``min_points`` valid pixels
    (default: a tenth of ``config.points``) only predict. ``on_record(record, step)`` sees each iteration
    as it happens, then ``observers`` with the localizer.

    ``up``: the map's up axis (rgbd_mcl.frames.UP_AXES); the filter runs in a z-up working
    frame and every pose handed out (records, trajectory) is in the map's own frame. ``evaluate_frame``:
    "base" compares T_map_base with the ground truth, "camera" compares T_map_base @ T_base_camera (the
    frame TUM's ground truth is given in); the figures of the summary are in that frame. ``prefetch``:
    frames decoded ahead on a thread of their own while the filter runs (0: decoded in the loop).
    """
    prepared = prepare(dataset, point_map, config=config, odometry=odometry, initial_pose=initial_pose,
                       init_sigma=init_sigma, min_points=min_points, oversample=oversample, up=up,
                       evaluate_frame=evaluate_frame)
    return prepared.run(executor=executor, on_record=on_record, observers=observers, prefetch=prefetch)


def build_map_from_dataset(
    dataset: Dataset,
    voxel: float = 0.02,
    stride: int = 1,
    *,
    max_depth: float | None = None,
    min_count: int = 1,
    check_depth: bool = True,
) -> ColorPointMap:
    """A coloured map from a dataset's frames posed by its ground truth (T_map_base @ T_base_camera),
    voxel-averaged at ``voxel`` metres from every ``stride``-th pixel; frames without ground truth are
    skipped. See rgbd_mcl.map.building.build_map. ``check_depth``: first compare two frames some way
    apart at their poses, and stop when a depth-unit mix-up would make them agree (check_map_depth_scale)."""
    gt = groundtruth_rows(dataset)
    if gt is None:
        raise DatasetError(f"{dataset.name}: map building needs ground-truth poses; the dataset has none")
    if stride < 1:
        raise ConfigError(f"stride: expected a whole number of pixels >= 1, got {stride}")
    ok: Bool = np.asarray(np.isfinite(gt).all(axis=(1, 2)))
    if not ok.any():
        raise DatasetError(f"{dataset.name}: no frame has a ground-truth pose")
    T_map_camera = gt @ np.asarray(dataset.T_base_camera, np.float64)
    if check_depth:
        check_map_depth_scale(dataset, T_map_camera, ok, max_depth)
    kept = (frame for frame, keep in zip(dataset.frames(), ok, strict=False) if keep)
    return build_map(kept, T_map_camera[ok], dataset.intrinsics, voxel, stride, max_depth, min_count)


def check_map_depth_scale(dataset: Dataset, T_map_camera: F64, ok: Bool, max_depth: float | None) -> None:
    """Two frames with ground truth, the second the first one whose camera lies AGREEMENT_BASELINE_M
    from the first's, compared at their poses (checks.check_depth_agreement); skipped when the camera
    hardly moves."""
    from rgbd_mcl.camera import backproject_image

    valid = np.flatnonzero(ok)
    if len(valid) < 2:
        return
    a = int(valid[0])
    travel = np.linalg.norm(T_map_camera[valid, :3, 3] - T_map_camera[a, :3, 3], axis=1)
    lo, hi = AGREEMENT_BASELINE_M
    far = np.flatnonzero(travel >= lo)
    if len(far) == 0:
        return
    reach = far[travel[far] <= hi]
    b = int(valid[reach[0] if len(reach) else far[0]])
    frames = {i: frame for i, frame in enumerate(itertools.islice(dataset.frames(), b + 1)) if i in (a, b)}
    if len(frames) < 2:
        return
    depth_b = frames[b].depth
    if max_depth is not None:
        depth_b = np.where(depth_b <= max_depth, depth_b, 0).astype(np.float32)
    points_b = backproject_image(depth_b, dataset.intrinsics, 8)[0].astype(np.float64)
    # the loaders that read raw depth units say how many per metre; others have no such number to suggest
    scale = getattr(dataset, "depth_scale", None)
    check_depth_agreement(frames[a].depth, points_b, invert(T_map_camera[a]) @ T_map_camera[b],
                          dataset.intrinsics, scale, f"{dataset.name}: frames {a} and {b}")
