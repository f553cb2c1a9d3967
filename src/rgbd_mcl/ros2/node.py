"""The localizer as a ROS 2 node over plain DDS: nav2_amcl's interface for an RGBD camera.

Subscribes: depth and colour ``sensor_msgs/Image`` (paired by stamp within ``sync_tolerance``),
``sensor_msgs/CameraInfo``, odometry from ``/tf`` (odom -> base_link) or ``nav_msgs/Odometry``,
``/tf_static`` (base_link -> camera), ``/initialpose`` and ``/reinitialize_global_localization``.
Publishes: ``/amcl_pose`` (with the filter's covariance), ``/particle_cloud`` (PoseArray), ``map -> odom``
on ``/tf`` (stamped ``transform_tolerance`` ahead, as nav2_amcl does), and the map once as a latched
``/map_cloud`` PointCloud2.

DDS listener threads only file samples away; one worker thread runs the filter on the newest frame pair,
so a slow iteration never blocks DDS: frames it could not take in time are dropped and counted.
"""

from __future__ import annotations

import bisect
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.errors import ConfigError, RgbdMclError
from rgbd_mcl.geometry import invert
from rgbd_mcl.ros2 import messages as m
from rgbd_mcl.ros2.dds import Bus
from rgbd_mcl.ros2.params import NodeParams


@dataclass
class NodeStats:
    """Counts and latencies (seconds from the later image's arrival to its /amcl_pose)."""

    processed: int = 0
    dropped_no_odometry: int = 0
    dropped_no_camera: int = 0
    waiting_for_pose: int = 0
    latencies_s: list[float] = field(default_factory=list)

    def summary(self, pairs: int, dropped_behind: int) -> dict[str, Any]:
        """The counts with the pairing's own: pairs made and those dropped because the worker was behind."""
        lat = np.asarray(self.latencies_s) * 1e3
        return {"pairs": pairs, "processed": self.processed, "dropped_behind": dropped_behind,
                "dropped_no_odometry": self.dropped_no_odometry, "dropped_no_camera": self.dropped_no_camera,
                "waiting_for_pose": self.waiting_for_pose,
                "latency_ms_median": float(np.median(lat)) if lat.size else None,
                "latency_ms_p95": float(np.percentile(lat, 95)) if lat.size else None}


class PoseTrack:
    """Time-stamped poses (T_odom_base) of one frame pair, looked up at a frame's stamp: the exact sample
    when a stamp matches one (within 1 ns), else interpolated between its neighbours."""

    def __init__(self, keep: int = 2000) -> None:
        self._t: list[float] = []
        self._T: list[F64] = []
        self._keep = keep
        self._lock = threading.Lock()

    def add(self, t: float, T: F64) -> None:
        with self._lock:
            i = bisect.bisect(self._t, t)
            self._t.insert(i, t)
            self._T.insert(i, T)
            if len(self._t) > self._keep:
                del self._t[0], self._T[0]

    def at(self, t: float) -> F64 | None:
        """T at ``t``, or None while no sample at or after ``t`` has arrived."""
        with self._lock:
            i = bisect.bisect_left(self._t, t - 1e-9)
            if i < len(self._t) and abs(self._t[i] - t) <= 1e-9:
                return self._T[i]
            if i == 0 or i >= len(self._t):
                return None
            t0, t1, T0, T1 = self._t[i - 1], self._t[i], self._T[i - 1], self._T[i]
        from rgbd_mcl.datasets.rosbag import interpolate_poses

        return interpolate_poses(np.array([t]), np.array([t0, t1]), np.stack([T0, T1]), 0.0)[0]


class _Pairs:
    """Depth and colour images paired by stamp; only the newest pair waits for the worker."""

    def __init__(self, tolerance: float, keep_all: bool = False) -> None:
        self.tolerance = tolerance
        self.depth: deque[tuple[float, Any, float]] = deque(maxlen=8)
        self.rgb: deque[tuple[float, Any, float]] = deque(maxlen=8)
        #: pairs waiting for the worker: the newest only, or every one in order with ``keep_all``
        self.pending: deque[tuple[float, Any, Any, float]] = deque(maxlen=None if keep_all else 1)
        self.cond = threading.Condition()
        self.superseded = 0
        self.made = 0

    def add(self, which: str, msg: Any) -> None:
        arrived = time.perf_counter()
        stamp = m.stamp_seconds(msg.header.stamp)
        with self.cond:
            mine, other = (self.depth, self.rgb) if which == "depth" else (self.rgb, self.depth)
            match = min(other, key=lambda e: abs(e[0] - stamp), default=None)
            if match is None or abs(match[0] - stamp) > self.tolerance:
                mine.append((stamp, msg, arrived))
                return
            other.remove(match)
            depth, rgb = (msg, match[1]) if which == "depth" else (match[1], msg)
            if len(self.pending) == self.pending.maxlen:
                self.superseded += 1  # the worker fell behind: the older pair is dropped
            self.made += 1
            self.pending.append((m.stamp_seconds(depth.header.stamp), depth, rgb, arrived))
            self.cond.notify()

    def take(self, timeout: float) -> tuple[float, Any, Any, float] | None:
        with self.cond:
            if not self.pending:
                self.cond.wait(timeout)
            return self.pending.popleft() if self.pending else None


class LocalizerNode:
    """The node. ``start()`` loads the map and opens the DDS endpoints; ``stop()`` closes everything."""

    def __init__(self, params: NodeParams, bus: Bus | None = None) -> None:
        if not params.map:
            raise ConfigError("parameter map: expected the path of a coloured point map (.ply, .pcd, .npz)")
        self.params = params
        self.bus = bus or Bus()
        self.stats = NodeStats()
        self.odometry = PoseTrack()
        self._pairs = _Pairs(params.sync_tolerance, keep_all=params.process_every_frame)
        self._static: dict[str, tuple[str, F64]] = {}  # child -> (parent, T_parent_child)
        self._intrinsics: Any = None
        self._pending_init: tuple[str, Any] | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        self.localizer: Any = None
        self._initialised = False
        self.error: BaseException | None = None

    # -- set-up --------------------------------------------------------------------------------------
    def start(self) -> None:
        from rgbd_mcl.map.io import read_map
        from rgbd_mcl.mcl.filter import FilterConfig
        from rgbd_mcl.mcl.localizer import Localizer
        from rgbd_mcl.parallel import make_executor
        from rgbd_mcl.pipeline.frames import pose_from_text

        p = self.params
        point_map = read_map(p.map)
        config = FilterConfig(particles=p.particles, points=p.points, state=p.state, seed=p.seed)  # type: ignore[arg-type]
        self._executor = make_executor(p.strategy, p.threads)
        self.localizer = Localizer(point_map, None, None, config, index=p.index, executor=self._executor,
                                   max_depth=p.max_depth or None)
        warm_up(self.localizer)
        if p.initial_pose:
            self.localizer.initialize(pose_from_text(p.initial_pose, "parameter initial_pose"))
        elif p.global_localization:
            self.localizer.initialize_global()
        self._initialised = bool(p.initial_pose or p.global_localization)
        bus = self.bus
        self._pose_writer = bus.writer("/amcl_pose", "geometry_msgs/msg/PoseWithCovarianceStamped", "latched")
        self._cloud_writer = bus.writer("/particle_cloud", "geometry_msgs/msg/PoseArray", "sensor_data")
        self._tf_writer = bus.writer("/tf", "tf2_msgs/msg/TFMessage", "tf")
        map_writer = bus.writer("/map_cloud", "sensor_msgs/msg/PointCloud2", "latched")
        map_writer.write(point_cloud_message(point_map, p.global_frame_id))
        bus.reader(p.depth_topic, "sensor_msgs/msg/Image", lambda msg: self._pairs.add("depth", msg), p.image_qos)
        bus.reader(p.rgb_topic, "sensor_msgs/msg/Image", lambda msg: self._pairs.add("rgb", msg), p.image_qos)
        bus.reader(p.camera_info_topic, "sensor_msgs/msg/CameraInfo", self._on_camera_info, "sensor_data")
        bus.reader("/tf", "tf2_msgs/msg/TFMessage", self._on_tf, "tf", ignore_local=True)
        bus.reader("/tf_static", "tf2_msgs/msg/TFMessage", self._on_tf_static, "latched")
        if p.odom_topic:
            bus.reader(p.odom_topic, "nav_msgs/msg/Odometry", self._on_odometry, "default")
        bus.reader("/initialpose", "geometry_msgs/msg/PoseWithCovarianceStamped", self._on_initial_pose, "default")
        bus.reader("/reinitialize_global_localization", "std_msgs/msg/Empty",
                   lambda _msg: self._request(("global", None)), "default")
        self._worker = threading.Thread(target=self._run, name="rgbd-mcl-node", daemon=True)
        self._worker.start()

    def summary(self) -> dict[str, Any]:
        """Frame counts and latencies so far (rgbd-mcl ros2 --stats)."""
        return self.stats.summary(self._pairs.made, self._pairs.superseded)

    def stop(self) -> None:
        self._stop.set()
        if self._worker is not None:
            with self._pairs.cond:
                self._pairs.cond.notify_all()
            self._worker.join(timeout=5.0)
        self.bus.close()
        if getattr(self, "_executor", None) is not None:
            self._executor.close()

    # -- DDS callbacks (listener threads: file away, never compute) ----------------------------------
    def _on_camera_info(self, msg: Any) -> None:
        if self._intrinsics is None:
            from rgbd_mcl.datasets.rosbag import intrinsics_from_camera_info

            try:
                self._intrinsics = intrinsics_from_camera_info(msg, self.params.camera_info_topic)
            except RgbdMclError as error:
                self.error = error

    def _on_tf(self, msg: Any) -> None:
        p = self.params
        for tf in msg.transforms:
            if tf.header.frame_id.lstrip("/") == p.odom_frame_id and tf.child_frame_id.lstrip("/") == p.base_frame_id:
                self.odometry.add(m.stamp_seconds(tf.header.stamp), m.matrix_from_pose(tf.transform))

    def _on_tf_static(self, msg: Any) -> None:
        with self._lock:
            for tf in msg.transforms:
                self._static[tf.child_frame_id.lstrip("/")] = (tf.header.frame_id.lstrip("/"),
                                                               m.matrix_from_pose(tf.transform))

    def _on_odometry(self, msg: Any) -> None:
        self.odometry.add(m.stamp_seconds(msg.header.stamp), m.matrix_from_pose(msg.pose.pose))

    def _on_initial_pose(self, msg: Any) -> None:
        cov = np.asarray(msg.pose.covariance, np.float64).reshape(6, 6)
        self._request(("pose", (m.matrix_from_pose(msg.pose.pose), cov)))

    def _request(self, what: tuple[str, Any]) -> None:
        with self._lock:
            self._pending_init = what

    # -- the worker -----------------------------------------------------------------------------------
    def _T_base_camera(self, camera_frame: str) -> F64 | None:
        """base_link -> camera from /tf_static (None until the chain is known)."""
        with self._lock:
            T, frame, seen = np.eye(4), camera_frame, 0
            while frame != self.params.base_frame_id:
                if frame not in self._static or seen > 32:
                    return None
                parent, T_parent_child = self._static[frame]
                T, frame, seen = T_parent_child @ T, parent, seen + 1
            return T

    def _apply_requests(self) -> None:
        with self._lock:
            request, self._pending_init = self._pending_init, None
        if request is None:
            return
        kind, value = request
        if kind == "global":
            self.localizer.initialize_global()
        else:
            T, cov = value
            self.localizer.initialize(T, cov if np.any(np.diag(cov) > 0) else None)
        self._initialised = True

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                pair = self._pairs.take(timeout=0.1)
                self._apply_requests()
                if pair is None:
                    continue
                self._process(*pair)
        except BaseException as error:  # noqa: BLE001  (reported by the command, which then stops)
            self.error = error

    def _process(self, stamp: float, depth_msg: Any, rgb_msg: Any, arrived: float) -> None:
        from rgbd_mcl.datasets.rosbag import depth_from_image, rgb_from_image

        p = self.params
        if not self._initialised:
            self.stats.waiting_for_pose += 1
            return
        camera_frame = depth_msg.header.frame_id.lstrip("/")
        T_base_camera = self._wait(lambda: self._T_base_camera(camera_frame) if self._intrinsics is not None else None)
        if T_base_camera is None:
            self.stats.dropped_no_camera += 1  # no CameraInfo or no base -> camera transform yet
            return
        T_odom_base = self._wait(lambda: self.odometry.at(stamp))
        if T_odom_base is None:
            self.stats.dropped_no_odometry += 1
            return
        loc = self.localizer
        if loc.intrinsics is None:
            loc.intrinsics = self._intrinsics
            loc.filter.T_base_camera = np.ascontiguousarray(T_base_camera)
        pose = loc.update(stamp, T_odom_base, depth_from_image(depth_msg, p.depth_topic),
                          rgb_from_image(rgb_msg, p.rgb_topic))
        self._publish(pose, T_odom_base)
        self.stats.processed += 1
        self.stats.latencies_s.append(time.perf_counter() - arrived)

    def _wait(self, lookup: Any) -> Any:
        """``lookup()`` once it is not None, waiting up to ``odom_wait`` (topics arrive in any order)."""
        deadline = time.perf_counter() + self.params.odom_wait
        while True:
            value = lookup()
            if value is not None or time.perf_counter() > deadline or self._stop.is_set():
                return value
            time.sleep(0.002)

    def _publish(self, pose: Any, T_odom_base: F64) -> None:
        p = self.params
        cov = [float(v) for v in np.asarray(pose.covariance).reshape(-1)]
        self._pose_writer.write(m.make(
            "geometry_msgs/msg/PoseWithCovarianceStamped", header=m.header(pose.stamp, p.global_frame_id),
            pose=m.make("geometry_msgs/msg/PoseWithCovariance", pose=m.pose_message(pose.T_map_base), covariance=cov)))
        T_map_odom = pose.T_map_base @ invert(T_odom_base)
        self._tf_writer.write(m.make("tf2_msgs/msg/TFMessage", transforms=[m.make(
            "geometry_msgs/msg/TransformStamped", header=m.header(pose.stamp + p.transform_tolerance, p.global_frame_id),
            child_frame_id=p.odom_frame_id, transform=m.transform_message(T_map_odom))]))
        if p.particle_cloud_every and pose.iteration % p.particle_cloud_every == 0:
            poses, _ = self.localizer.particles()
            self._cloud_writer.write(m.make("geometry_msgs/msg/PoseArray", header=m.header(pose.stamp, p.global_frame_id),
                                            poses=[m.pose_message(T) for T in poses]))


def warm_up(localizer: Any) -> None:
    """Compile (or load) the filter's kernels before the first frame, on a throwaway filter over the same
    index: the node's own filter keeps its random streams, so its poses equal an offline run's."""
    from dataclasses import replace

    from rgbd_mcl.mcl.localizer import Localizer
    from rgbd_mcl.mcl.observation import Observation

    point_map = localizer.point_map
    pick = np.linspace(0, len(point_map) - 1, 16).astype(int)
    scratch = Localizer(point_map, None, None, replace(localizer.config, particles=8), index=localizer.index)
    scratch.initialize(np.eye(4))
    for _ in range(2):
        scratch.update_observation(0.0, np.eye(4), Observation(point_map.xyz[pick], point_map.hsv[pick]))


def point_cloud_message(point_map: Any, frame_id: str) -> Any:
    """The map as sensor_msgs/PointCloud2: x, y, z float32 and PCL's packed rgb float32 (16 bytes a point)."""
    n = len(point_map)
    rgb = point_map.rgb.astype(np.uint32)
    packed = ((rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]).astype(np.uint32)
    data = np.empty((n, 4), np.float32)
    data[:, :3] = point_map.xyz
    data[:, 3] = packed.view(np.float32)
    fields = [m.make("sensor_msgs/msg/PointField", name=name, offset=4 * i, datatype=7, count=1)
              for i, name in enumerate(("x", "y", "z", "rgb"))]
    return m.make("sensor_msgs/msg/PointCloud2", header=m.header(0.0, frame_id), height=1, width=n, fields=fields,
                  is_bigendian=False, point_step=16, row_step=16 * n, data=data.tobytes(), is_dense=True)
