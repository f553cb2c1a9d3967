"""ROS 1 and ROS 2 bags as a Dataset, read with the ``rosbags`` library (extra ``rgbd-mcl[rosbag]``).

What is read:

* depth: ``sensor_msgs/Image`` in ``16UC1``/``mono16`` (millimetres) or ``32FC1`` (metres, NaN = none),
  registered to the colour image (same size, e.g. RealSense's ``aligned_depth_to_color``);
* colour: ``sensor_msgs/Image`` in ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` or ``mono8``;
* intrinsics: the first ``sensor_msgs/CameraInfo`` of the depth (else colour) camera;
* odometry (optional): ``nav_msgs/Odometry``, T_odom_base interpolated to each frame's time;
* mount: ``/tf_static`` chained from the odometry's child frame (the base) to the image's frame;
* ground truth (optional): ``geometry_msgs/PoseStamped`` or ``nav_msgs/Odometry`` of the base.

Topics default to the usual driver names, else to the only topic of the right type; colour and depth
are paired by header stamp within ``max_dt``. A frame's timestamp is its depth image's header stamp.
Only stamps are read up front; images are decoded when frames are iterated.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl._validate import shown
from rgbd_mcl.camera import Intrinsics, RGBDFrame
from rgbd_mcl.datasets.base import checked_mount, warn_unpaired
from rgbd_mcl.errors import ConfigError, DatasetError, brief
from rgbd_mcl.evaluation import associate
from rgbd_mcl.rosmsg import (
    chain,
    depth_from_image,
    distortion_ignored,
    frame_name,
    intrinsics_from_camera_info,
    rgb_from_image,
    stamp_seconds,
    transform_matrix,
)
from rgbd_mcl.trajectory import POSE_MAX_GAP_S, POSE_TOLERANCE_S, poses_at

PathLike = str | os.PathLike[str]

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TF = "tf2_msgs/msg/TFMessage"

DEFAULT_DEPTH_TOPICS = (
    "/camera/aligned_depth_to_color/image_raw",
    "/camera/depth_registered/image_raw",
    "/camera/depth_registered/image_rect",
    "/camera/depth/image_rect_raw",
    "/camera/depth/image_raw",
    "/camera/depth/image",
)
DEFAULT_RGB_TOPICS = (
    "/camera/color/image_raw",
    "/camera/color/image_rect_color",
    "/camera/rgb/image_color",
    "/camera/rgb/image_rect_color",
    "/camera/rgb/image_raw",
)
DEFAULT_ODOMETRY_TOPICS = ("/odom", "/odometry", "/odometry/filtered")
TF_STATIC_TOPIC = "/tf_static"
#: Largest metadata.yaml opened: a bag's is a few kilobytes, one of thousands of topics or files under a megabyte
#: (rosbags parses it whole, 0.4 s a megabyte).
METADATA_LIMIT = 1 << 20


def _rosbags() -> Any:
    """The rosbags modules this loader needs, or an error naming the extra that installs them."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as e:
        raise ConfigError(
            "reading ROS bags needs the optional 'rosbags' package: pip install 'rgbd-mcl[rosbag]'"
        ) from e
    return AnyReader, Stores, get_typestore


def _stamp(msg: Any, what: str) -> float:
    return stamp_seconds(msg.header.stamp, what)


# ------------------------------------------------------------------------------------------------- bags


#: The command-line option that names each topic (rgbd-mcl localize / map build).
_TOPIC_OPTIONS = {"depth": "depth-topic", "colour": "rgb-topic", "camera info": "camera-info-topic",
                  "odometry": "odom-topic"}

class _Topics(NamedTuple):
    depth: str
    rgb: str
    camera_info: str
    odometry: str | None
    groundtruth: str | None


class RosbagDataset:
    """A ROS 1 ``.bag`` file or a ROS 2 bag folder (``metadata.yaml``) as a Dataset (see the module)."""

    def __init__(
        self,
        path: PathLike,
        *,
        depth_topic: str | None = None,
        rgb_topic: str | None = None,
        camera_info_topic: str | None = None,
        odometry_topic: str | None = None,
        groundtruth_topic: str | None = None,
        base_frame: str | None = None,
        T_base_camera: F64 | None = None,
        max_dt: float = 0.02,
        pose_max_dt: float = POSE_TOLERANCE_S,
    ) -> None:
        self.path = self._bag_path(Path(path))
        self.name = self.path.stem if self.path.suffix == ".bag" else self.path.name
        self.max_dt, self.pose_max_dt = float(max_dt), float(pose_max_dt)
        with self._reader() as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
            self.topics = self._choose_topics(
                types, depth_topic, rgb_topic, camera_info_topic, odometry_topic, groundtruth_topic
            )
            depth_stamps, self._camera_frame = self._stamps(reader, self.topics.depth)
            rgb_stamps, rgb_frame = self._stamps(reader, self.topics.rgb)
            info, self.intrinsics = self._camera_info(reader, self.topics.camera_info)
            odom = self._pose_track(reader, self.topics.odometry)
            truth = self._pose_track(reader, self.topics.groundtruth)
            tf_static = self._static_transforms(reader, types)
        i_depth, i_rgb = associate(depth_stamps, rgb_stamps, self.max_dt)
        if len(i_depth) == 0:
            raise DatasetError(
                f"{self.path}: no {self.topics.depth} and {self.topics.rgb} stamps lie within max_dt={max_dt} s"
            )
        warn_unpaired(self.path, len(i_depth), (self.topics.rgb, len(rgb_stamps)), (self.topics.depth, len(depth_stamps)),
                      self.max_dt)
        if rgb_frame != self._camera_frame:
            warnings.warn(f"{self.path}: colour images are in frame {shown(rgb_frame)}, depth in "
                          f"{shown(self._camera_frame)}: each depth pixel takes the colour of the same pixel, which "
                          "is right only for depth registered to colour (a driver's aligned_depth_to_color or "
                          "depth_registered topics, in the colour camera's frame)", stacklevel=2)
        ignored = distortion_ignored(info)
        if ignored is not None:
            warnings.warn(f"{self.path}:{self.topics.camera_info}: {ignored}", stacklevel=2)
        self._depth_index, self._rgb_index = i_depth, i_rgb
        self._timestamps = depth_stamps[i_depth]
        self._odometry_child = odom[2] if odom is not None else None
        self._odometry = (
            None if odom is None else poses_at(odom[0], odom[1], self._timestamps, pose_max_dt)
        )
        self._groundtruth = (
            None if truth is None else poses_at(truth[0], truth[1], self._timestamps, pose_max_dt)
        )
        base = base_frame or self._odometry_child
        if T_base_camera is not None:
            self.T_base_camera: F64 = checked_mount(T_base_camera)
        elif base is None or frame_name(base) == self._camera_frame:
            self.T_base_camera = np.eye(4)  # no base named: the camera is the base
        else:
            self.T_base_camera = checked_mount(self._chain(tf_static, frame_name(base), self._camera_frame),
                                               f"{self.path}: /tf_static")

    # -- opening --------------------------------------------------------------------------------------
    @staticmethod
    def _bag_path(path: Path) -> Path:
        folder = None
        if path.is_file() and path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
            folder = path.parent  # a ROS 2 storage file: the bag is its folder
        elif path.is_file() and path.suffix == ".bag":
            return path
        elif path.is_dir() and (path / "metadata.yaml").is_file():
            folder = path
        if folder is not None:
            size = (folder / "metadata.yaml").stat().st_size  # rosbags parses it whole: 300 MB took hours
            if size > METADATA_LIMIT:
                raise DatasetError(f"{folder / 'metadata.yaml'}: {size:,} bytes; a bag's metadata is a few "
                                   f"kilobytes (at most {METADATA_LIMIT:,} read)")
            return folder
        raise DatasetError(
            f"{path}: not a ROS bag; expected a ROS 1 .bag file or a ROS 2 folder with metadata.yaml"
        )

    @contextmanager
    def _reader(self) -> Iterator[Any]:
        """An open AnyReader; the bag's own errors become DatasetErrors naming it."""
        AnyReader, Stores, get_typestore = _rosbags()
        store = get_typestore(Stores.ROS1_NOETIC if self.path.suffix == ".bag" else Stores.ROS2_HUMBLE)
        try:
            reader = AnyReader([self.path], default_typestore=store)
            reader.open()
        except Exception as e:  # rosbags raises several unrelated types for unreadable bags
            raise DatasetError(f"{self.path}: cannot open bag: {brief(e)}") from e
        try:
            yield reader
        finally:
            reader.close()

    def _messages(self, reader: Any, topic: str) -> Iterator[Any]:
        conns = [c for c in reader.connections if c.topic == topic]
        try:
            for conn, _, raw in reader.messages(connections=conns):
                yield reader.deserialize(raw, conn.msgtype)
        except DatasetError:
            raise
        except Exception as e:
            raise DatasetError(f"{self.path}:{topic}: cannot read message: {brief(e)}") from e

    def _camera_info(self, reader: Any, topic: str) -> tuple[Any, Intrinsics]:
        """The first CameraInfo and its intrinsics, which every frame takes; later ones that describe
        another camera (a zoom, a driver restarted at another resolution, a broken K) are said."""
        first: Any = None
        other, count = None, 0
        for count, msg in enumerate(self._messages(reader, topic), start=1):
            if first is None:
                first, intrinsics = msg, intrinsics_from_camera_info(msg, f"{self.path}:{topic}")
            elif other is None:
                try:
                    same = intrinsics_from_camera_info(msg, f"{self.path}:{topic}[{count - 1}]") == intrinsics
                except DatasetError:
                    same = False
                other = None if same else count - 1
        if first is None:
            raise DatasetError(f"{self.path}: topic {topic} has no messages")
        if other is not None:
            warnings.warn(f"{self.path}:{topic}: message {other} (of {count}) describes another camera than the "
                          f"first ({intrinsics.width}x{intrinsics.height}, fx {intrinsics.fx:g}); every frame takes "
                          "the first's intrinsics", stacklevel=3)
        return first, intrinsics

    # -- topics ---------------------------------------------------------------------------------------
    def _choose_topics(
        self,
        types: dict[str, str],
        depth: str | None,
        rgb: str | None,
        info: str | None,
        odom: str | None,
        truth: str | None,
    ) -> _Topics:
        images = sorted(t for t, m in types.items() if m == IMAGE)
        depth = self._pick(
            types, depth, IMAGE, DEFAULT_DEPTH_TOPICS, [t for t in images if "depth" in t], "depth"
        )
        rgb = self._pick(
            types, rgb, IMAGE, DEFAULT_RGB_TOPICS, [t for t in images if "depth" not in t], "colour"
        )
        infos = sorted(t for t, m in types.items() if m == CAMERA_INFO)
        siblings = [t.rsplit("/", 1)[0] + "/camera_info" for t in (depth, rgb)]
        info = self._pick(types, info, CAMERA_INFO, tuple(siblings), infos, "camera info")
        if (
            odom is not None
            or any(types.get(t) == ODOMETRY for t in DEFAULT_ODOMETRY_TOPICS)
            or sum(m == ODOMETRY for m in types.values()) == 1
        ):
            odom = self._pick(
                types,
                odom,
                ODOMETRY,
                DEFAULT_ODOMETRY_TOPICS,
                sorted(t for t, m in types.items() if m == ODOMETRY),
                "odometry",
            )
        if truth is not None and types.get(truth) not in (ODOMETRY, POSE_STAMPED):
            raise DatasetError(
                f"{self.path}: ground-truth topic {shown(truth)} is {shown(types.get(truth, 'missing'))}; "
                f"expected {POSE_STAMPED} or {ODOMETRY}"
            )
        return _Topics(depth, rgb, info, odom, truth)

    def _pick(
        self,
        types: dict[str, str],
        given: str | None,
        msgtype: str,
        defaults: tuple[str, ...],
        candidates: list[str],
        what: str,
    ) -> str:
        if given is not None:
            if types.get(given) != msgtype:
                found = shown(types.get(given, "not in the bag"))
                raise DatasetError(f"{self.path}: {what} topic {shown(given)} is {found}; expected {msgtype}")
            return given
        for topic in defaults:
            if types.get(topic) == msgtype:
                return topic
        named = [t for t in candidates if t.isprintable()]  # a ROS name holds no newline or control character
        if len(named) == 1:
            return named[0]
        listed = ", ".join(shown(t) for t in sorted(t for t, m in types.items() if m == msgtype)) or "none"
        compressed = sorted(t for t, m in types.items() if m == COMPRESSED_IMAGE) if msgtype == IMAGE else []
        unread = (f"; its {COMPRESSED_IMAGE} topics ({', '.join(map(shown, compressed))}) are not read: record the raw images, "
                  "or republish them raw (image_transport's republish) and record that") if compressed else ""
        raise DatasetError(
            f"{self.path}: cannot tell which topic is the {what} ({msgtype} topics: {listed}); "
            f"name it (--{_TOPIC_OPTIONS[what]}){unread}"
        )

    # -- stamps and poses -----------------------------------------------------------------------------
    def _stamps(self, reader: Any, topic: str) -> tuple[F64, str]:
        """Header stamps (increasing) and the one frame of a topic's images: a camera whose frame changes
        within the topic has no one mount to localize it with."""
        stamps: list[float] = []
        frame = None
        for k, msg in enumerate(self._messages(reader, topic)):
            t = _stamp(msg, f"{self.path}:{topic}[{k}] header stamp")
            if stamps and not t > stamps[-1]:
                raise DatasetError(
                    f"{self.path}:{topic}: message {k} has stamp {t:.9f} s, not after the previous "
                    f"{stamps[-1]:.9f} s; expected header stamps in increasing order"
                )
            stamps.append(t)
            name = frame_name(msg.header.frame_id)
            if frame is None:
                frame = name
            elif name != frame:
                raise DatasetError(
                    f"{self.path}:{topic}[{k}]: frame {shown(name)}; expected {shown(frame)}, the frame of the "
                    "messages before (one camera, one mount per topic)"
                )
        if not stamps or frame is None:
            raise DatasetError(f"{self.path}: topic {topic} has no messages")
        return np.array(stamps), frame

    def _pose_track(self, reader: Any, topic: str | None) -> tuple[F64, F64, str] | None:
        """(stamps (n,), poses (n, 4, 4), child frame) of an Odometry or PoseStamped topic, in stamp order."""
        if topic is None:
            return None
        stamps, poses, child = [], [], ""
        for k, msg in enumerate(self._messages(reader, topic)):
            pose = msg.pose.pose if hasattr(msg, "child_frame_id") else msg.pose
            child = child or str(getattr(msg, "child_frame_id", ""))
            stamps.append(_stamp(msg, f"{self.path}:{topic}[{k}] header stamp"))
            poses.append(transform_matrix(pose.position, pose.orientation, f"{self.path}:{topic}[{k}]"))
        if not stamps:
            raise DatasetError(f"{self.path}: topic {topic} has no messages")
        order = np.argsort(stamps, kind="stable")
        t = np.array(stamps)[order]
        keep = np.concatenate([[True], np.diff(t) > 0])  # repeated stamps: keep the first
        return t[keep], np.stack(poses)[order][keep], child

    def _static_transforms(self, reader: Any, types: dict[str, str]) -> dict[str, tuple[str, F64]]:
        """child frame -> (parent frame, T_parent_child) from /tf_static."""
        edges: dict[str, tuple[str, F64]] = {}
        if types.get(TF_STATIC_TOPIC) != TF:
            return edges
        for k, msg in enumerate(self._messages(reader, TF_STATIC_TOPIC)):
            for tf in msg.transforms:
                what = f"{self.path}:{TF_STATIC_TOPIC}[{k}] {shown(tf.header.frame_id)} -> {shown(tf.child_frame_id)}"
                T = transform_matrix(tf.transform.translation, tf.transform.rotation, what)
                edges[frame_name(tf.child_frame_id)] = (frame_name(tf.header.frame_id), T)
        return edges

    def _chain(self, edges: dict[str, tuple[str, F64]], base: str, camera: str) -> F64:
        """T_base_camera through the static tree: both frames expressed in their common root."""
        T = chain(edges, base, camera)
        if T is None:
            known = ", ".join(shown(f) for f in sorted(set(edges) | {p for p, _ in edges.values()})) or "none"
            raise DatasetError(
                f"{self.path}: no {TF_STATIC_TOPIC} chain from the base frame {base!r} to the camera frame "
                f"{camera!r} (static frames: {known}); pass base_frame or T_base_camera"
            )
        return T

    # -- the Dataset protocol -------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._timestamps)

    def timestamps(self) -> F64:
        return self._timestamps.copy()

    def frames(self) -> Iterator[RGBDFrame]:
        """Frames in time order, decoded as the bag is read: each topic from a reader of its own, so that
        however far apart the bag logged a pair's two images, only those two wait in memory."""
        with self._reader() as depth_reader, self._reader() as rgb_reader:
            depths = self._wanted(depth_reader, self.topics.depth, self._depth_index)
            rgbs = self._wanted(rgb_reader, self.topics.rgb, self._rgb_index)
            for k in range(len(self)):
                yield self._frame(k, next(depths), next(rgbs))

    def _wanted(self, reader: Any, topic: str, indices: Any) -> Iterator[Any]:
        """The topic's messages at ``indices`` (its message numbers), in that order, deserialized one at a
        time; the few that come before their turn (pairs matched across each other) wait."""
        want = {int(i): n for n, i in enumerate(indices)}
        early: dict[int, Any] = {}
        conns = [c for c in reader.connections if c.topic == topic]
        numbered = enumerate(reader.messages(connections=conns))
        try:
            for n in range(len(want)):
                while n not in early:
                    try:
                        i, (conn, _, raw) = next(numbered)
                    except StopIteration:
                        raise DatasetError(f"{self.path}: bag ended after {n} of {len(self)} frames ({topic})") from None
                    if i in want:
                        early[want[i]] = reader.deserialize(raw, conn.msgtype)
                yield early.pop(n)
        except DatasetError:
            raise
        except Exception as e:
            raise DatasetError(f"{self.path}: cannot read images ({topic}): {brief(e)}") from e

    def _frame(self, k: int, depth_msg: Any, rgb_msg: Any) -> RGBDFrame:
        what = f"{self.path}:{self.topics.depth}[{self._depth_index[k]}]"
        depth = depth_from_image(depth_msg, what, self.intrinsics)
        rgb = rgb_from_image(rgb_msg, f"{self.path}:{self.topics.rgb}[{self._rgb_index[k]}]", self.intrinsics)
        return RGBDFrame(float(self._timestamps[k]), depth, rgb)

    def odometry(self) -> F64 | None:
        """T_odom_base (n, 4, 4) at the frames (rgbd_mcl.trajectory.poses_at), or None without an odometry
        topic."""
        if self._odometry is None:
            return None
        missing = np.flatnonzero(np.isnan(self._odometry).any(axis=(1, 2)))
        if len(missing):
            raise DatasetError(
                f"{self.path}:{self.topics.odometry}: no odometry at {len(missing)} frames (first: frame "
                f"{missing[0]} at {self._timestamps[missing[0]]:.6f} s): more than {self.pose_max_dt} s beyond "
                f"its ends, or in a gap over {POSE_MAX_GAP_S} s"
            )
        return self._odometry.copy()

    def groundtruth(self) -> F64 | None:
        """T_world_base (n, 4, 4) from the ground-truth topic (NaN rows outside it), or None."""
        return None if self._groundtruth is None else self._groundtruth.copy()
