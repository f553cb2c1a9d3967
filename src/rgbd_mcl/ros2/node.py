"""The localizer as a ROS 2 lifecycle node on rclpy: nav2_amcl's interface for an RGBD camera.

Subscribes: depth and colour ``sensor_msgs/Image`` (paired by stamp within ``sync_tolerance``),
``sensor_msgs/CameraInfo``, odometry from ``/tf`` (odom -> base_link) or ``nav_msgs/Odometry``,
``/tf_static`` (base_link -> camera) and ``/initialpose``. Services (std_srvs/Empty):
``reinitialize_global_localization``, ``request_nomotion_update``. Publishes: ``amcl_pose`` (the filter's
covariance; reliable, transient local, depth 1), ``particle_cloud`` (nav2_msgs/ParticleCloud; sensor-data
QoS), ``map -> odom`` on ``/tf`` stamped ``transform_tolerance`` ahead, and the map once on the latched
``map_cloud`` (PointCloud2).

Callbacks on the rclpy executor only file messages away; one worker thread runs the filter on the newest
frame pair, so a slow iteration never blocks a subscription: frames it could not take in time are dropped
and counted. A bad message (wrong encoding or size, a CameraInfo of zeros, a NaN pose) is logged in one
line and dropped; the node keeps running.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from rgbd_mcl import rosmsg
from rgbd_mcl._types import F64
from rgbd_mcl._validate import shown
from rgbd_mcl.errors import ConfigError, RgbdMclError
from rgbd_mcl.ros2.interfaces import RclpyTypes, message_class, require_rclpy
from rgbd_mcl.ros2.params import DYNAMIC, NODE_NAME, NodeParams, defaults, params_from_values
from rgbd_mcl.ros2.sync import FramePairs, PoseTrack, moved_enough, wait_for

require_rclpy()

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.service import Service

TYPES = RclpyTypes()
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST)
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
TF_STATIC_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE_IMAGES = QoSProfile(depth=30, reliability=ReliabilityPolicy.RELIABLE)


@dataclass
class NodeStats:
    """Counts and latencies (seconds from the later image's arrival to its amcl_pose)."""

    processed: int = 0
    corrected: int = 0
    dropped_no_odometry: int = 0
    dropped_no_camera: int = 0
    dropped_bad_message: int = 0
    waiting_for_pose: int = 0
    latencies_s: list[float] = field(default_factory=list)
    #: how long each processed frame waited for the odometry that covers its stamp
    odometry_waits_s: list[float] = field(default_factory=list)

    def summary(self, pairs: int, dropped_behind: int) -> dict[str, Any]:
        """The counts with the pairing's own: pairs made and those dropped because the worker was behind."""
        lat = np.asarray(self.latencies_s) * 1e3
        return {"pairs": pairs, "processed": self.processed, "corrected": self.corrected,
                "dropped_behind": dropped_behind, "dropped_no_odometry": self.dropped_no_odometry,
                "dropped_no_camera": self.dropped_no_camera, "dropped_bad_message": self.dropped_bad_message,
                "waiting_for_pose": self.waiting_for_pose,
                "latency_ms_median": float(np.median(lat)) if lat.size else None,
                "latency_ms_p95": float(np.percentile(lat, 95)) if lat.size else None,
                "odometry_wait_ms_median": float(np.median(self.odometry_waits_s) * 1e3) if self.odometry_waits_s else None}


class LocalizerNode(LifecycleNode):
    """The node. With ``autostart`` (the default) it configures and activates itself; otherwise a
    lifecycle manager drives it (configure loads the map and compiles the filter)."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        for name, value in defaults().items():
            described = ParameterDescriptor(
                description=("applies at once" if name in DYNAMIC else "read when the node is configured"))
            try:
                self.declare_parameter(name, value, described)
            except (InvalidParameterTypeException, InvalidParameterValueException) as error:
                given = self._parameter_overrides.get(name)
                raise ConfigError(f"parameter {name}: expected {type(value).__name__} like {value!r}, got "
                                  f"{getattr(given, 'value', given)!r}") from error
        unknown = sorted(set(self._parameter_overrides) - set(defaults()) - {"use_sim_time"})
        if unknown:
            self.get_logger().error(f"unknown parameter(s) ignored: {', '.join(unknown)}")
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.params = self._read_params()
        self.stats = NodeStats()
        #: what stopped the filter's worker (the command then stops), and why the last configure failed
        self.error: BaseException | None = None
        self.configure_error: RgbdMclError | None = None
        self.localizer: Any = None
        self._configured = False
        self._active = False
        self._activated_at = 0.0
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        self._lock = threading.Lock()
        self._endpoints: list[Any] = []
        self._executor: Any = None  # the filter's (rgbd_mcl.parallel), made at configure
        self._said: dict[str, float] = {}

    # -- parameters ----------------------------------------------------------------------------------
    def _read_params(self, changed: dict[str, Any] | None = None) -> NodeParams:
        values = {name: self.get_parameter(name).value for name in defaults()}
        values.update(changed or {})
        return params_from_values(values)

    def _on_set_parameters(self, parameters: list[Parameter[Any]]) -> SetParametersResult:
        changed = {p.name: p.value for p in parameters}
        if self._configured:
            fixed = sorted(n for n in changed if n not in DYNAMIC)
            if fixed:
                return SetParametersResult(successful=False, reason=(
                    f"{', '.join(fixed)}: read when the node is configured; deactivate and clean it up first"))
        try:
            params = self._read_params(changed)
        except RgbdMclError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self.params = params
        if self._configured:
            self._pairs.tolerance = params.sync_tolerance
        return SetParametersResult(successful=True)

    # -- lifecycle -----------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self._configure()
        except RgbdMclError as error:
            self.get_logger().error(f"configure failed: {error}")
            self.configure_error = error
            return TransitionCallbackReturn.FAILURE
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._activated_at = time.perf_counter()
        self._active = True
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return super().on_shutdown(state)

    def _configure(self) -> None:
        from rgbd_mcl.map.disk_cache import read_map_cached
        from rgbd_mcl.parallel import make_executor
        from rgbd_mcl.pipeline.checks import pose_off_map
        from rgbd_mcl.pipeline.config import build_localizer

        p = self.params
        if not p.map:
            raise RgbdMclError("parameter map: expected the path of a coloured point map (.ply, .pcd, .npz, .las, .laz)")
        point_map = read_map_cached(p.map)
        config = p.localizer_config()
        self._executor = make_executor(config.strategy, config.threads)
        self.localizer = build_localizer(config, point_map, None, None, self._executor)
        warm_up(self.localizer)
        self._initialised = False
        if p.set_initial_pose:
            T_start = p.T_map_base_initial()
            off = pose_off_map(T_start, point_map)
            if off is not None:
                raise ConfigError(f"parameter initial_pose: {off}")
            self.localizer.initialize(T_start)
            self._initialised = True
        elif p.global_localization:
            self.localizer.initialize_global()
            self._initialised = True
        self._camera_frame: str | None = None  # the images' frame, whose mount the filter took
        self._spread = p.global_localization and not p.set_initial_pose  # a global spread, its mount unchecked
        self._odometry = PoseTrack()
        self._pairs = FramePairs(p.sync_tolerance, keep_all=p.process_every_frame)
        self._static: dict[str, tuple[str, F64]] = {}
        self._intrinsics: Any = None
        self._pending: tuple[str, Any] | None = None
        self._force_update = False
        self._T_odom_updated: F64 | None = None
        self._last: tuple[F64, F64] | None = None  # T_map_odom, covariance of the last update
        self._make_endpoints(point_map)
        self._stop.clear()
        self._worker = threading.Thread(target=self._run, name="rgbd-mcl-filter", daemon=True)
        self._worker.start()
        self._configured = True

    def _make_endpoints(self, point_map: Any) -> None:
        p = self.params
        cloud_type = self._particle_cloud_type()
        self._cloud_type = cloud_type
        self._pose_pub = self.create_lifecycle_publisher(message_class(rosmsg.POSE_WITH_COVARIANCE), "amcl_pose", LATCHED)
        self._cloud_pub = self.create_lifecycle_publisher(message_class(cloud_type), "particle_cloud",
                                                          qos_profile_sensor_data)
        self._tf_pub = self.create_lifecycle_publisher(message_class(rosmsg.TF_MESSAGE), "/tf", TF_QOS)
        map_pub = self.create_publisher(message_class(rosmsg.POINT_CLOUD), "map_cloud", LATCHED)
        map_pub.publish(rosmsg.point_cloud_message(point_map.xyz, point_map.rgb, p.global_frame_id, TYPES))
        image_qos = qos_profile_sensor_data if p.image_qos == "sensor_data" else RELIABLE_IMAGES
        image = message_class(rosmsg.IMAGE)
        self._map_pub = map_pub
        self._endpoints = [
            self.create_subscription(image, p.depth_topic, lambda msg: self._on_image("depth", msg), image_qos),
            self.create_subscription(image, p.rgb_topic, lambda msg: self._on_image("rgb", msg), image_qos),
            self.create_subscription(message_class(rosmsg.CAMERA_INFO), p.camera_info_topic, self._on_camera_info,
                                     qos_profile_sensor_data),
            self.create_subscription(message_class(rosmsg.TF_MESSAGE), "/tf", self._on_tf, TF_QOS),
            self.create_subscription(message_class(rosmsg.TF_MESSAGE), "/tf_static", self._on_tf_static, TF_STATIC_QOS),
            self.create_subscription(message_class(rosmsg.POSE_WITH_COVARIANCE), "initialpose",
                                     self._on_initial_pose, 10),
            self.create_service(message_class("std_srvs/srv/Empty"), "reinitialize_global_localization",
                                self._on_global),
            self.create_service(message_class("std_srvs/srv/Empty"), "request_nomotion_update", self._on_nomotion),
        ]
        if p.odom_topic:
            self._endpoints.append(self.create_subscription(message_class("nav_msgs/msg/Odometry"), p.odom_topic,
                                                           self._on_odometry, 50))

    def _particle_cloud_type(self) -> str:
        try:
            message_class(rosmsg.PARTICLE_CLOUD)
            return rosmsg.PARTICLE_CLOUD
        except RgbdMclError as error:
            self.get_logger().warning(f"particle_cloud as geometry_msgs/PoseArray: nav2_msgs unavailable ({error})")
            return rosmsg.POSE_ARRAY

    def _teardown(self) -> None:
        self._active = False
        self._stop.set()
        if self._worker is not None:
            with self._pairs.cond:
                self._pairs.cond.notify_all()
            self._worker.join(timeout=10.0)
            self._worker = None
        if self._configured:
            for publisher in (self._pose_pub, self._cloud_pub, self._tf_pub):
                self.destroy_lifecycle_publisher(publisher)
            self.destroy_publisher(self._map_pub)
            for endpoint in self._endpoints:
                (self.destroy_service if isinstance(endpoint, Service) else self.destroy_subscription)(endpoint)
            self._endpoints = []
        if getattr(self, "_executor", None) is not None:
            self._executor.close()
            self._executor = None
        self._configured = False

    @property
    def configured(self) -> bool:
        return self._configured

    def summary(self) -> dict[str, Any]:
        """Frame counts and latencies so far (rgbd-mcl ros2 --stats)."""
        pairs = getattr(self, "_pairs", None)
        return self.stats.summary(pairs.made if pairs else 0, pairs.superseded if pairs else 0)

    # -- callbacks (the executor's thread: file away, never compute) ---------------------------------
    def _drop(self, what: str, error: Exception) -> None:
        """A bad message: dropped, with one log line (the same line at most once a second: a camera
        sending the wrong encoding at 30 Hz does not flood the log)."""
        self.stats.dropped_bad_message += 1
        line, now = f"dropped {what}: {error}", time.monotonic()
        if now - self._said.get(line, -1e9) >= 1.0:
            self._said[line] = now
            self.get_logger().error(line)

    def _on_image(self, which: str, msg: Any) -> None:
        try:
            self._pairs.add(which, msg)
        except RgbdMclError as error:  # a stamp that is not a time
            self._drop(self.params.depth_topic if which == "depth" else self.params.rgb_topic, error)

    def _on_camera_info(self, msg: Any) -> None:
        topic = self.params.camera_info_topic
        try:
            intrinsics = rosmsg.intrinsics_from_camera_info(msg, topic)
        except RgbdMclError as error:
            self._drop(topic, error)
            return
        if self._intrinsics is None:
            self._intrinsics = intrinsics
            ignored = rosmsg.distortion_ignored(msg)
            if ignored is not None:
                self.get_logger().warning(f"{topic}: {ignored}")

    def _on_tf(self, msg: Any) -> None:
        p = self.params
        for tf in msg.transforms:
            if rosmsg.frame_name(tf.header.frame_id) == p.odom_frame_id and rosmsg.frame_name(tf.child_frame_id) == p.base_frame_id:
                try:
                    self._add_odometry(rosmsg.stamp_seconds(tf.header.stamp, "/tf header stamp"),
                                       rosmsg.matrix_from_pose(tf.transform, "/tf"))
                except RgbdMclError as error:
                    self._drop("/tf", error)

    def _on_tf_static(self, msg: Any) -> None:
        with self._lock:
            for tf in msg.transforms:
                try:
                    T = rosmsg.matrix_from_pose(tf.transform, "/tf_static")
                except RgbdMclError as error:
                    self._drop("/tf_static", error)
                    continue
                self._static[rosmsg.frame_name(tf.child_frame_id)] = (rosmsg.frame_name(tf.header.frame_id), T)

    def _on_odometry(self, msg: Any) -> None:
        topic = self.params.odom_topic
        try:
            self._add_odometry(rosmsg.stamp_seconds(msg.header.stamp, f"{topic} header stamp"),
                               rosmsg.matrix_from_pose(msg.pose.pose, topic))
        except RgbdMclError as error:
            self._drop(topic, error)

    def _add_odometry(self, stamp: float, T_odom_base: F64) -> None:
        back = self._odometry.add(stamp, T_odom_base)
        if back is not None:  # as tf2's listener does on a jump back in time
            self.get_logger().warning(f"odometry time jumped back {back:.3g} s (a replay restarted?): its history "
                                      "is cleared")

    def _on_initial_pose(self, msg: Any) -> None:
        from rgbd_mcl.mcl.filter import check_regeneration_sigma
        from rgbd_mcl.mcl.state import state_sigma_from_covariance
        from rgbd_mcl.pipeline.checks import pose_off_map

        try:
            if rosmsg.frame_name(msg.header.frame_id) not in ("", self.params.global_frame_id):
                raise RgbdMclError(f"frame {msg.header.frame_id!r}; expected {self.params.global_frame_id!r}")
            T = rosmsg.matrix_from_pose(msg.pose.pose, "initialpose")
            cov = rosmsg.covariance_matrix(msg.pose.covariance, "initialpose covariance")
            if self.localizer is not None:
                off = pose_off_map(T, self.localizer.point_map)
                if off is not None:
                    raise RgbdMclError(off)
                check_regeneration_sigma("initialpose covariance (standard deviations)", [
                    float(v) for v in state_sigma_from_covariance(cov, self.localizer.config.dim)])
        except RgbdMclError as error:
            self._drop("initialpose", error)
            return
        self._request(("pose", (T, cov)))
        self.get_logger().info(f"initial pose x {T[0, 3]:.3f} y {T[1, 3]:.3f}")

    def _on_global(self, request: Any, response: Any) -> Any:
        self._request(("global", None))
        return response

    def _on_nomotion(self, request: Any, response: Any) -> Any:
        self._force_update = True
        return response

    def _request(self, what: tuple[str, Any]) -> None:
        with self._lock:
            self._pending = what

    # -- the worker ----------------------------------------------------------------------------------
    def _T_base_camera(self, camera_frame: str) -> F64 | None:
        """base_link -> camera from /tf_static (None until the chain is known)."""
        with self._lock:
            return rosmsg.chain(self._static, self.params.base_frame_id, camera_frame)

    def _apply_requests(self) -> None:
        with self._lock:
            request, self._pending = self._pending, None
        if request is None:
            return
        kind, value = request
        if kind == "global":
            self.localizer.initialize_global()
            self._spread = True
        else:
            T, cov = value
            try:
                self.localizer.initialize(T, cov if np.any(np.diag(cov) > 0) else None)
            except RgbdMclError as error:
                self._drop("initialpose", error)
                return
        self._initialised = True
        self._T_odom_updated = None

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                pair = self._pairs.take(timeout=0.1)
                self._apply_requests()
                if pair is None:
                    continue
                if not self._active:
                    continue
                self._process(*pair)
        except BaseException as error:  # noqa: BLE001  (reported by the command, which then stops)
            self.error = error

    def _process(self, stamp: float, depth_msg: Any, rgb_msg: Any, arrived: float) -> None:
        p = self.params
        if not self._initialised:
            self.stats.waiting_for_pose += 1
            return
        camera_frame = rosmsg.frame_name(depth_msg.header.frame_id)
        if self._camera_frame is not None and camera_frame != self._camera_frame:
            self._drop(p.depth_topic, RgbdMclError(
                f"frame {camera_frame!r}; expected {self._camera_frame!r}, the camera frame of the frames before "
                f"(the filter holds its mount)"))
            return
        T_base_camera = self._wait(lambda: self._T_base_camera(camera_frame) if self._intrinsics is not None else None)
        if T_base_camera is None:
            self.stats.dropped_no_camera += 1  # no CameraInfo or no base -> camera transform yet
            return
        waited = time.perf_counter()
        T_odom_base = self._odometry.wait_at(stamp, p.odom_wait, self._activated_at, self._stop)
        self.stats.odometry_waits_s.append(time.perf_counter() - waited)
        if T_odom_base is None:
            self.stats.dropped_no_odometry += 1
            return
        loc = self.localizer
        if loc.intrinsics is None:
            loc.intrinsics = self._intrinsics
            loc.filter.T_base_camera = np.ascontiguousarray(T_base_camera)
            self._camera_frame = camera_frame
        if self._spread:  # once per global spread, with the mount the filter holds
            self._spread = False
            if np.allclose(loc.filter.T_base_camera, np.eye(4)):
                self.get_logger().warning(
                    f"global localization spreads {p.base_frame_id} level on the map's floor, and the mount "
                    f"{p.base_frame_id} -> {shown(camera_frame)} is the identity: the camera is taken to lie on the floor, "
                    "looking up; publish on /tf_static where it sits on the robot (rgbd-mcl localize --global "
                    "refuses a run without one)")
        update = (self._T_odom_updated is None or self._force_update or self._last is None
                  or moved_enough(self._T_odom_updated, T_odom_base, p.update_min_d, p.update_min_a))
        if update:
            images = self._images(depth_msg, rgb_msg)
            if images is None:
                return
            self._correct(stamp, T_odom_base, *images)
        T_map_odom, covariance = self._last  # type: ignore[misc]
        self._publish(stamp, T_map_odom @ T_odom_base, covariance, T_map_odom)
        self.stats.processed += 1
        self.stats.latencies_s.append(time.perf_counter() - arrived)

    def _images(self, depth_msg: Any, rgb_msg: Any) -> tuple[F64, Any] | None:
        """The pair decoded (depth in metres, RGB), or None when it cannot be read or does not match
        CameraInfo: the pair is dropped with one log line."""
        p, k = self.params, self.localizer.intrinsics
        try:
            depth = rosmsg.depth_from_image(depth_msg, p.depth_topic, k)
            rgb = rosmsg.rgb_from_image(rgb_msg, p.rgb_topic, k)
        except RgbdMclError as error:
            self._drop(f"{p.depth_topic} + {p.rgb_topic}", error)
            return None
        return depth, rgb

    def _correct(self, stamp: float, T_odom_base: F64, depth: F64, rgb: Any) -> None:
        """One filter update on the frame; the map -> odom it gives is what the node publishes until the
        next, and the particle cloud every particle_cloud_every updates."""
        p, loc = self.params, self.localizer
        self._force_update = False
        self.stats.corrected += 1
        pose = loc.update(stamp, T_odom_base, depth, rgb, resample=self.stats.corrected % p.resample_interval == 0)
        self._T_odom_updated = T_odom_base
        self._last = (rosmsg.map_to_odom(pose.T_map_base, T_odom_base), pose.covariance)
        if p.particle_cloud_every and pose.iteration % p.particle_cloud_every == 0:
            poses, weights = loc.particles()
            self._cloud_pub.publish(rosmsg.particle_cloud(stamp, p.global_frame_id, poses, weights, TYPES,
                                                          self._cloud_type))

    def _wait(self, lookup: Any) -> Any:
        """``lookup()`` once it is not None, waiting up to ``odom_wait`` (topics arrive in any order)."""
        deadline = time.perf_counter() + self.params.odom_wait
        return wait_for(lookup, lambda: deadline, self._stop)

    def _publish(self, stamp: float, T_map_base: F64, covariance: F64, T_map_odom: F64) -> None:
        p = self.params
        self._pose_pub.publish(rosmsg.pose_with_covariance(stamp, p.global_frame_id, T_map_base, covariance, TYPES))
        if p.tf_broadcast:
            self._tf_pub.publish(rosmsg.tf_message(
                [(stamp + p.transform_tolerance, p.global_frame_id, p.odom_frame_id, T_map_odom)], TYPES))


def warm_up(localizer: Any) -> None:
    """Compile (or load) the filter's kernels before the first frame, on a throwaway filter over the same
    index: the node's own filter keeps its random streams, so its poses equal an offline run's."""
    from rgbd_mcl.mcl.localizer import Localizer
    from rgbd_mcl.mcl.observation import Observation

    point_map = localizer.point_map
    pick = np.linspace(0, len(point_map) - 1, 16).astype(int)
    scratch = Localizer(point_map, None, None, replace(localizer.config, particles=8, adaptive=None),
                        index=localizer.index)
    scratch.initialize(np.eye(4))
    for _ in range(2):
        scratch.update_observation(0.0, np.eye(4), Observation(point_map.xyz[pick], point_map.hsv[pick]))

