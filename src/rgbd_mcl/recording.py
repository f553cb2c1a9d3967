"""An interactive 3-D recording of a run for the Rerun viewer (optional extra ``rerun``: rerun-sdk).

``rerun FILE.rrd`` opens it. What it holds, on the timelines ``iteration`` and ``time`` (the frame stamps):

- ``world/map``: the coloured point map, once (static);
- ``world/particles``: the weighted particle set each iteration (before resampling), coloured by weight
  from dark blue (least) to yellow (most; particles.npz has the weights themselves);
- ``world/estimate``: T_map_base (a transform with axes), its 2-sigma position ellipsoid
  ``world/estimate_covariance`` and the path so far ``world/estimate_path``;
- ``world/groundtruth`` and ``world/odometry``: the true pose and the dead-reckoning path (odometry chained
  from the start, the drift the filter removes), where the source has them;
- ``world/estimate/camera``: the camera frustum (pinhole) at the estimate, with the colour image (JPEG)
  and depth image (metres) where the source gives whole frames, else the observed points;
- ``plots/...``: position error and its 2-sigma (cm), heading error (degrees), ESS and particle count,
  time per phase (ms); NaN errors (no ground truth) leave gaps.
"""

from __future__ import annotations

import io
import os
import queue
import threading
from datetime import timedelta
from pathlib import Path
from typing import Any, Self

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.camera import RGBDFrame
from rgbd_mcl.color import rgb_from_hsv, uint8_from_unit
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import invert
from rgbd_mcl.mcl.filter import PHASES
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.mcl.observation import Observation
from rgbd_mcl.pipeline.run import Record
from rgbd_mcl.pipeline.snapshots import pose_rows

#: Map points sent to the viewer at most (a random subset beyond).
MAX_MAP_POINTS = 400_000
#: The paths are re-sent whole every this many iterations (and at the end).
PATH_EVERY = 10
#: Iterations waiting for the writer thread at most.
QUEUE_FRAMES = 32
#: Seconds the recording batches its messages before writing them.
FLUSH_SECONDS = 2.0
#: The scalar plots and the names of their series.
SERIES = {"plots/position_cm": ["position error", "2-sigma (x-y)"], "plots/heading_error_deg": ["heading error"],
          "plots/particles": ["effective sample size", "particles"], "plots/timing_ms": list(PHASES)}


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError as error:
        raise ConfigError("--rerun needs rerun-sdk: pip install 'rgbd-mcl[rerun]'") from error
    return rr


def weight_colors(weights: F64) -> np.ndarray:
    """uint8 RGB (N, 3) from weights: dark blue (least) to yellow (most), scaled per set (viridis ends)."""
    w = np.asarray(weights, np.float64)
    span = w.max() - w.min() if w.size else 0.0
    t = (w - w.min()) / span if span > 0 else np.ones_like(w)
    low, high = np.array([68, 1, 84], float), np.array([253, 231, 37], float)
    return (low + t[:, None] * (high - low)).astype(np.uint8)


def jpeg(rgb: np.ndarray, quality: int = 85) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb, np.uint8)).save(buffer, format="JPEG", quality=quality)
    return buffer.getvalue()


class RerunRecorder:
    """A run observer (rgbd_mcl.pipeline.run.RunObserver) that writes a Rerun recording to ``path``."""

    def __init__(self, path: str | os.PathLike[str], name: str = "rgbd-mcl", images: bool = True) -> None:
        rr = _rerun()
        self.rr = rr
        self.path = Path(path)
        self.images = images
        # batch for seconds, not the default 200 ms: each flush compacts and writes chunks, which cost
        # the filter's cores five times more per log call (measured); close() flushes the rest
        batching = rr.ChunkBatcherConfig()
        batching.flush_tick = timedelta(seconds=FLUSH_SECONDS)
        batching.flush_num_bytes = 32 << 20
        self.stream = rr.RecordingStream(application_id=name, batcher_config=batching)
        self.path.parent.mkdir(parents=True, exist_ok=True)  # a new folder, as check_outputs allows
        self.stream.save(str(self.path))
        self.stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._started = False
        self._paths: dict[str, list[np.ndarray]] = {"estimate": [], "groundtruth": [], "odometry": []}
        self._T_map_odom: F64 | None = None
        self._rows: list[tuple[int, float, list[list[float]]]] = []
        self._error: Exception | None = None
        # bounded: a writer that falls behind slows the run down rather than filling memory with frames
        self._queue: queue.Queue[tuple[Any, tuple[Any, ...]] | None] = queue.Queue(maxsize=QUEUE_FRAMES)
        self._thread = threading.Thread(target=self._work, name="rerun-writer", daemon=True)
        self._thread.start()

    def _start(self, point_map: Any, K: Any, T: F64) -> None:
        rr, log = self.rr, self.stream.log
        keep = np.arange(len(point_map))
        if keep.size > MAX_MAP_POINTS:
            keep = np.sort(np.random.default_rng(0).choice(keep.size, MAX_MAP_POINTS, replace=False))
        log("world/map", rr.Points3D(point_map.xyz[keep], colors=point_map.rgb[keep], radii=0.006), static=True)
        if K is not None:
            log("world/estimate/camera/image", rr.Pinhole(
                focal_length=[K.fx, K.fy], principal_point=[K.cx, K.cy], resolution=[K.width, K.height],
                image_plane_distance=0.3), static=True)
        log("world/estimate/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
        log("world/estimate", rr.TransformAxes3D(0.3), static=True)
        for entity, names in SERIES.items():
            log(entity, rr.SeriesLines(names=names), static=True)

    def __call__(self, localizer: Localizer, record: Record, step: Step) -> None:
        """Hand the iteration to the writer thread: converting and logging run beside the filter, whose
        kernels release the GIL, instead of in its loop. Only the particle set is copied (the next
        predict-only step would move it); the rest is not changed after the step."""
        if self._error is not None:
            raise ConfigError(f"--rerun: writing {self.path} failed: {self._error}") from self._error
        if not self._started:
            self._started = True
            self._queue.put((self._start, (localizer.point_map, localizer.intrinsics, localizer.T_base_camera)))
        states, weights = localizer.filter.weighted_particles()
        self._queue.put((self._log, (record, step, states.copy(), weights.copy(), localizer.config.points)))

    def _work(self) -> None:
        while (item := self._queue.get()) is not None:
            if self._error is None:
                try:
                    item[0](*item[1])
                except Exception as error:  # noqa: BLE001 (any failure: reported by the next __call__ or close())
                    self._error = error

    def _log(self, record: Record, step: Step, states: F64, weights: F64, points: int) -> None:
        rr, log = self.rr, self.stream.log
        self.stream.set_time("iteration", sequence=record.iteration)
        self.stream.set_time("time", duration=record.timestamp)
        poses = pose_rows(states)
        # weights as colours only: a separate weight column (AnyValues) costs more than all the rest
        log("world/particles", rr.Points3D(poses[:, :3], colors=weight_colors(weights), radii=0.01))
        T = record.T_map_base
        log("world/estimate", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        cov = np.asarray(record.estimate.covariance[:3, :3], np.float64)
        values, vectors = np.linalg.eigh(cov)
        if np.linalg.det(vectors) < 0:
            vectors[:, 0] = -vectors[:, 0]
        half = 2.0 * np.sqrt(np.clip(values, 0.0, None))  # 2 sigma along each principal axis
        # the ellipsoid is logged in the map frame: position covariance is over map x, y, z
        log("world/estimate_covariance", rr.Ellipsoids3D(
            centers=[T[:3, 3]], half_sizes=[np.maximum(half, 1e-4)], quaternions=[_quat_xyzw(vectors)],
            colors=[(255, 80, 80, 120)], fill_mode=rr.components.FillMode.TransparentFillMajorWireframe))
        self._paths["estimate"].append(T[:3, 3].copy())
        if step.T_map_base_true is not None:
            log("world/groundtruth", rr.Points3D([step.T_map_base_true[:3, 3]], colors=[(40, 40, 40)], radii=0.03))
            self._paths["groundtruth"].append(step.T_map_base_true[:3, 3].copy())
        if self._T_map_odom is None:
            start = step.T_map_base_true if step.T_map_base_true is not None else T
            self._T_map_odom = start @ invert(step.T_odom_base)
        self._paths["odometry"].append((self._T_map_odom @ step.T_odom_base)[:3, 3])
        self._sensor(step.sensor, points)
        self._scalars(record)
        if record.iteration % PATH_EVERY == 0:
            self._log_paths()

    def _sensor(self, sensor: RGBDFrame | Observation | None, points: int) -> None:
        rr, log = self.rr, self.stream.log
        if isinstance(sensor, RGBDFrame) and self.images:
            log("world/estimate/camera/image/rgb", rr.EncodedImage(contents=jpeg(sensor.rgb), media_type="image/jpeg"))
            log("world/estimate/camera/image/depth", rr.DepthImage(np.asarray(sensor.depth, np.float32), meter=1.0))
        elif isinstance(sensor, Observation):
            n = min(len(sensor), points)  # about as many as the filter weighs by
            log("world/estimate/camera/points", rr.Points3D(
                sensor.points[:n], colors=uint8_from_unit(rgb_from_hsv(sensor.hsv[:n])), radii=0.008))

    def _scalars(self, record: Record) -> None:
        """Buffer this iteration's plot values; they go out as columns with the paths (one call per plot
        for many iterations: a log call costs more than its data here)."""
        cov = record.estimate.covariance
        two_sigma = 200.0 * np.sqrt(max(cov[0, 0] + cov[1, 1], 0.0))
        self._rows.append((record.iteration, record.timestamp, [
            [100.0 * record.position_error_m, two_sigma], [record.yaw_error_deg],
            [record.estimate.ess, float(record.estimate.particles)],
            [record.timings_ms.get(p, np.nan) for p in PHASES]]))

    def _send_scalars(self) -> None:
        if not self._rows:
            return
        rr = self.rr
        indexes = [rr.TimeColumn("iteration", sequence=[r[0] for r in self._rows]),
                   rr.TimeColumn("time", duration=[r[1] for r in self._rows])]
        for k, entity in enumerate(SERIES):
            values = np.array([r[2][k] for r in self._rows], np.float64)
            self.stream.send_columns(entity, indexes=indexes, columns=rr.Scalars.columns(scalars=values))
        self._rows = []

    def _log_paths(self) -> None:
        self._send_scalars()
        rr, log = self.rr, self.stream.log
        colours = {"estimate": (220, 40, 40), "groundtruth": (30, 30, 30), "odometry": (240, 150, 0)}
        for name, points in self._paths.items():
            if len(points) > 1:
                log(f"world/{name}_path", rr.LineStrips3D([np.array(points)], colors=[colours[name]], radii=0.01))

    def close(self) -> None:
        """Drain the writer thread, send the paths and plots, flush the file."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        if self._error is None:
            self._log_paths()
        self.stream.flush()
        self.stream.disconnect()
        if self._error is not None:
            error, self._error = self._error, None
            raise ConfigError(f"--rerun: writing {self.path} failed: {error}") from error

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _quat_xyzw(R: F64) -> F64:
    """Unit quaternion (x, y, z, w) of a rotation matrix (3, 3); Shepperd's method, without scipy's
    per-call overhead (this runs every iteration)."""
    t = np.trace(R)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0, 0.0, 0.0, (R[k, j] - R[j, k]) / s]
        q[i], q[j], q[k] = 0.25 * s, (R[j, i] + R[i, j]) / s, (R[k, i] + R[i, k]) / s
    return np.asarray(q) / np.linalg.norm(q)
