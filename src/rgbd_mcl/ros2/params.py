"""The node's parameters: one place, with defaults, units and checks; declared as ROS 2 parameters.

Names are nav2_amcl's where the idea is the same (``min_particles``/``max_particles``, ``alpha1``..``alpha4``,
``update_min_d``/``update_min_a``, ``resample_interval``, ``recovery_alpha_slow``/``_fast``, ``transform_tolerance``, ``tf_broadcast``,
``global_frame_id``, ``odom_frame_id``, ``base_frame_id``, ``set_initial_pose``, ``initial_pose.x`` ...),
else those of ``rgbd-mcl localize``'s options. A params file is the YAML ``--ros-args --params-file`` takes::

    rgbd_mcl:
      ros__parameters:
        map: /maps/flat.ply
        max_particles: 300
        depth_topic: /camera/aligned_depth_to_color/image_raw
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rgbd_mcl._limits import MAX_POSITION_M, max_particles
from rgbd_mcl._types import F64
from rgbd_mcl._validate import shown
from rgbd_mcl.errors import ConfigError

#: A topic name as ROS 2 allows it (rmw_validate_full_topic_name, relative names and ~ too): rclpy would
#: refuse any other only when the node subscribes, after the node has started.
TOPIC_NAME = re.compile(r"(~/|/)?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")

if TYPE_CHECKING:
    from rgbd_mcl.pipeline.config import LocalizerConfig

NODE_NAME = "rgbd_mcl"


@dataclass(frozen=True)
class NodeParams:
    """Every parameter of the node; lengths in metres, angles in radians, times in seconds."""

    #: the coloured point map (.ply, .pcd, .npz, .las, .laz), metres, in the map frame
    map: str = ""
    #: a configuration file (YAML or JSON: `rgbd-mcl calibrate`'s output, a run's summary.json) for what has
    #: no parameter of its own: the sensor model, the motion noise's floors, resampling, motion adaptation;
    #: the parameters below keep their meaning over it. Empty: the defaults
    config: str = ""
    #: particle count bounds; equal: a fixed count, else KLD sampling between them (nav2_amcl's)
    min_particles: int = 200
    max_particles: int = 200
    #: points of each frame per iteration (|Z'|)
    points: int = 300
    state: str = "planar"
    index: str = "grid"
    seed: int = 0
    strategy: str = "serial"
    threads: int = 1
    #: ignore depth readings beyond this (0: no limit)
    max_depth: float = 0.0
    #: motion noise (standard deviations, linear in the motion): rotation per radian turned, rotation per
    #: metre driven, translation per metre driven, translation per radian turned (nav2_amcl's order)
    alpha1: float = 0.05
    alpha2: float = 0.02
    alpha3: float = 0.05
    alpha4: float = 0.01
    #: a correction once the robot has moved this far or turned this much since the last one
    update_min_d: float = 0.01
    update_min_a: float = 0.01
    #: resample after every this many corrections (nav2_amcl's); between them the weights multiply
    resample_interval: int = 1
    #: running means of the likelihood that trigger random particles (both 0: no recovery)
    recovery_alpha_slow: float = 0.0
    recovery_alpha_fast: float = 0.0
    depth_topic: str = "/camera/depth/image_raw"
    rgb_topic: str = "/camera/color/image_raw"
    camera_info_topic: str = "/camera/color/camera_info"
    #: nav_msgs/Odometry topic; empty: odometry from /tf (odom_frame_id -> base_frame_id)
    odom_topic: str = ""
    #: images as ROS 2 sensor data (best effort: frames may be lost on a busy link) or "reliable"
    image_qos: str = "sensor_data"
    global_frame_id: str = "map"
    odom_frame_id: str = "odom"
    base_frame_id: str = "base_link"
    #: broadcast map -> odom on /tf, stamped transform_tolerance ahead of the frame (nav2_amcl's)
    tf_broadcast: bool = True
    transform_tolerance: float = 1.0
    #: depth and colour images pair when their stamps differ by at most this
    sync_tolerance: float = 0.02
    #: how long a frame waits for odometry covering its stamp, counted from the newest odometry's arrival
    #: (a stopped stream drops frames at once), and, at the start, for CameraInfo and /tf_static, before it
    #: is dropped
    odom_wait: float = 0.25
    #: start from initial_pose (else wait for /initialpose, or global_localization)
    set_initial_pose: bool = False
    initial_pose_x: float = 0.0
    initial_pose_y: float = 0.0
    initial_pose_z: float = 0.0
    initial_pose_roll: float = 0.0
    initial_pose_pitch: float = 0.0
    initial_pose_yaw: float = 0.0
    #: start with global localization over the map's free floor
    global_localization: bool = False
    #: process every frame in order, however far behind (replays and tests); default: the newest only
    process_every_frame: bool = False
    #: publish the particle cloud every this many filter updates (0: never)
    particle_cloud_every: int = 1
    #: configure and activate at start; false: wait for a lifecycle manager
    autostart: bool = True

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value: Any = getattr(self, f.name)
            want = type(f.default)
            if type(value) is not want:
                raise ConfigError(f"parameter {ros_name(f.name)}: expected {_kind(want)}, got {value!r}")
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"parameter {ros_name(f.name)}: expected a finite number, got {value!r}")
        choices = {"image_qos": ("sensor_data", "reliable")}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ConfigError(f"parameter {name}: expected one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        # the command line's limits (rgbd_mcl._limits): threads a few times the cores, particles within the
        # memory budget, so a params file cannot ask for what `localize` would refuse
        particles = min(100_000, max_particles())
        bounds = {"min_particles": (4, particles), "max_particles": (4, particles), "points": (1, 100_000),
                  "seed": (0, 2**32 - 1), "resample_interval": (1, 1000), "particle_cloud_every": (0, 1_000_000)}
        for name, (lo, hi) in bounds.items():
            if not lo <= getattr(self, name) <= hi:
                raise ConfigError(f"parameter {name}: expected a whole number in {lo}..{hi}, got {getattr(self, name)}")
        if self.min_particles > self.max_particles:
            raise ConfigError(f"parameter min_particles: expected <= max_particles ({self.max_particles}), "
                              f"got {self.min_particles}")
        limits = {"alpha1": 10.0, "alpha2": 10.0, "alpha3": 10.0, "alpha4": 10.0, "update_min_d": 100.0,
                  "update_min_a": math.pi, "recovery_alpha_slow": 1.0, "recovery_alpha_fast": 1.0,
                  "transform_tolerance": 60.0, "sync_tolerance": 10.0, "odom_wait": 60.0, "max_depth": 1000.0}
        for name, top in limits.items():
            if not 0.0 <= getattr(self, name) <= top:
                raise ConfigError(f"parameter {name}: expected a number in 0..{top:g}, got {getattr(self, name)}")
        if (self.recovery_alpha_slow > 0) != (self.recovery_alpha_fast > 0) or (
                self.recovery_alpha_fast and self.recovery_alpha_fast <= self.recovery_alpha_slow):
            raise ConfigError("parameters recovery_alpha_slow, recovery_alpha_fast: expected both 0 (no recovery) "
                              f"or 0 < slow < fast, got {self.recovery_alpha_slow}, {self.recovery_alpha_fast}")
        for axis in "xyz":
            if not abs(getattr(self, f"initial_pose_{axis}")) <= MAX_POSITION_M:
                raise ConfigError(f"parameter initial_pose.{axis}: expected at most {MAX_POSITION_M:.0e} m from the "
                                  f"origin, got {getattr(self, f'initial_pose_{axis}')}")
        for angle in ("roll", "pitch", "yaw"):
            if not abs(getattr(self, f"initial_pose_{angle}")) <= 2 * math.pi:
                raise ConfigError(f"parameter initial_pose.{angle}: expected an angle in -2 pi..2 pi rad, got "
                                  f"{getattr(self, f'initial_pose_{angle}')}")
        frames = ("global_frame_id", "odom_frame_id", "base_frame_id")
        for name in frames:
            frame = getattr(self, name).strip("/")
            if not frame or not all(c.isprintable() and not c.isspace() for c in frame):
                raise ConfigError(f"parameter {name}: expected a frame name (no spaces), got {getattr(self, name)!r}")
            object.__setattr__(self, name, frame)  # ROS 1's "/map" is tf2's "map": the node compares and publishes it
        names = [getattr(self, name) for name in frames]
        if len(set(names)) != len(names):  # map -> odom -> base_link: a frame twice breaks the tf tree
            raise ConfigError(f"parameters {', '.join(frames)}: expected three different frames (REP-105's map, "
                              f"odom, base_link), got {', '.join(names)}")
        for name in ("depth_topic", "rgb_topic", "camera_info_topic", "odom_topic"):
            topic = getattr(self, name)
            if not (TOPIC_NAME.fullmatch(topic) or (name == "odom_topic" and not topic)):
                raise ConfigError(f"parameter {name}: expected a ROS 2 topic name (letters, digits and _ in tokens "
                                  f"that do not start with a digit, separated by /), got {topic!r}")
        try:  # the state, index, strategy and threads as every entry point checks them (and the config file,
            # read again at configure, as the map is: a reconfigure takes an edited calibration)
            self.localizer_config()
        except ConfigError as e:
            raise ConfigError(f"parameter {e}") from e

    def localizer_config(self) -> LocalizerConfig:
        """The LocalizerConfig these parameters describe (the one every entry point builds) over the
        ``config`` file's filter: nav2_amcl's alphas as the motion noise, equal particle bounds as a fixed
        count, recovery when its alphas are set, a max_depth of 0 as no limit."""
        from rgbd_mcl.mcl.filter import FilterConfig
        from rgbd_mcl.mcl.kld import KLDConfig
        from rgbd_mcl.mcl.recovery import RecoveryConfig
        from rgbd_mcl.pipeline.config import LocalizerConfig, localizer_config_from_file

        try:
            base = localizer_config_from_file(self.config, "file").filter if self.config else FilterConfig()
        except ConfigError as e:
            raise ConfigError(f"config: {e}") from e
        adaptive = None if self.min_particles == self.max_particles else KLDConfig(self.min_particles,
                                                                                  self.max_particles)
        motion = dataclasses.replace(base.motion, rot_per_rad=self.alpha1, rot_per_m=self.alpha2,
                                     trans_per_m=self.alpha3, trans_per_rad=self.alpha4)
        recovery = None if not self.recovery_alpha_fast else RecoveryConfig(
            alpha_slow=self.recovery_alpha_slow, alpha_fast=self.recovery_alpha_fast)
        filter_config = dataclasses.replace(base, particles=self.max_particles, points=self.points,
                                            state=self.state, seed=self.seed, motion=motion, adaptive=adaptive)
        return LocalizerConfig(filter=filter_config, index=self.index, strategy=self.strategy, threads=self.threads,
                               max_depth=self.max_depth or None, recovery=recovery)

    def T_map_base_initial(self) -> F64:
        """initial_pose as T_map_base (4, 4): x, y, z and roll, pitch, yaw (extrinsic x-y-z, REP-103)."""
        from scipy.spatial.transform import Rotation

        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler(
            "xyz", [self.initial_pose_roll, self.initial_pose_pitch, self.initial_pose_yaw]).as_matrix()
        T[:3, 3] = [self.initial_pose_x, self.initial_pose_y, self.initial_pose_z]
        return T


def parameters_from_config(config: LocalizerConfig, config_file: str) -> tuple[dict[str, Any], list[str]]:
    """The node's parameters (ROS names) for ``config``, the way back from NodeParams.localizer_config:
    ``config_file``, a file holding ``config``'s document, carries what has no parameter (the sensor model,
    the motion floors, resampling, adaptation); returns the parameters and what they cannot carry (a KLD
    or recovery field beside its bounds and alphas), each as one line."""
    from rgbd_mcl.mcl.kld import KLDConfig
    from rgbd_mcl.mcl.recovery import RecoveryConfig

    f, recovery, lost = config.filter, config.recovery, []
    lo, hi = (f.adaptive.min_particles, f.adaptive.max_particles) if f.adaptive else (f.particles, f.particles)
    if f.adaptive is not None and f.adaptive != KLDConfig(lo, hi):
        lost.append("adaptive: the node's KLD sampling takes only min_particles and max_particles")
    if f.adaptive is not None and f.particles != hi:
        lost.append(f"particles: the node starts tracking with max_particles ({hi}), not {f.particles}")
    if recovery is not None and recovery != RecoveryConfig(alpha_slow=recovery.alpha_slow,
                                                           alpha_fast=recovery.alpha_fast):
        lost.append("recovery: the node takes only alpha_slow and alpha_fast")
    values = {"config": config_file, "min_particles": lo, "max_particles": hi, "points": f.points,
              "state": f.state, "index": config.index, "seed": f.seed, "strategy": config.strategy,
              "threads": config.threads, "max_depth": float(config.max_depth or 0.0),
              "alpha1": f.motion.rot_per_rad, "alpha2": f.motion.rot_per_m, "alpha3": f.motion.trans_per_m,
              "alpha4": f.motion.trans_per_rad,
              "recovery_alpha_slow": recovery.alpha_slow if recovery else 0.0,
              "recovery_alpha_fast": recovery.alpha_fast if recovery else 0.0}
    return values, lost


#: Parameters a running (configured) node takes at once; the others are read when it is configured.
DYNAMIC = frozenset({"update_min_d", "update_min_a", "tf_broadcast", "transform_tolerance",
                     "particle_cloud_every", "odom_wait", "sync_tolerance"})


def ros_name(field: str) -> str:
    """The ROS parameter name of a field: ``initial_pose_x`` -> ``initial_pose.x`` (nav2_amcl's)."""
    return field.replace("initial_pose_", "initial_pose.", 1) if field.startswith("initial_pose_") else field


def field_name(parameter: str) -> str:
    return parameter.replace("initial_pose.", "initial_pose_", 1)


def _kind(want: type) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}[want]


def defaults() -> dict[str, Any]:
    """ROS parameter name -> default value, in declaration order."""
    return {ros_name(f.name): f.default for f in dataclasses.fields(NodeParams)}


def params_from_values(values: dict[str, Any]) -> NodeParams:
    """NodeParams from ROS parameter values (names as ros_name gives them); ints given for floats are taken."""
    fields = {f.name: f for f in dataclasses.fields(NodeParams)}
    typed: dict[str, Any] = {}
    for key, value in values.items():
        name = field_name(key)
        if name not in fields:
            raise ConfigError(f"parameter {shown(key)}: unknown; expected one of {', '.join(defaults())}")
        if type(fields[name].default) is float and type(value) is int:
            value = float(value)
        typed[name] = value
    return NodeParams(**typed)
