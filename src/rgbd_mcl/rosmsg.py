"""ROS messages to and from the library's arrays and poses: the one conversion module shared by the bag
reader, ``localize --out-bag``, the ROS 2 node and its player.

Nothing here imports ROS. Readers take any object with the message's fields (rclpy's, rosbags' ROS 1
and ROS 2 classes); builders take ``types``, a function from a type name (``geometry_msgs/msg/Pose``) to
its class, so that the same code fills rclpy messages for the node and rosbags messages for a bag.
Poses are (4, 4) float64 transforms named by frames (T_parent_child); stamps are float seconds.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np

from rgbd_mcl._limits import MAX_POSITION_M, QUAT_NORM_TOL
from rgbd_mcl._types import F32, F64, U8
from rgbd_mcl.camera import Intrinsics, check_intrinsics
from rgbd_mcl.errors import DatasetError
from rgbd_mcl.geometry import invert, matrix_from_xyz_quat, xyz_quat_from_matrix

#: A type name (``pkg/msg/Name``) to its message class. It may also have ``octets(array) -> value``, the
#: form its library takes for a uint8[] field (rclpy: array.array, fast; rosbags, the default: ndarray).
Types = Callable[[str], Any]

POSE_WITH_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
PARTICLE_CLOUD = "nav2_msgs/msg/ParticleCloud"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POINT_CLOUD = "sensor_msgs/msg/PointCloud2"
_MM = 1000.0


# ------------------------------------------------------------------------------------------- readers


def stamp_seconds(stamp: Any, what: str = "header stamp") -> float:
    """Seconds of a builtin_interfaces/Time (ROS 2 sec/nanosec or ROS 1 secs/nsecs); a nanosecond part of
    a second or more is an error naming ``what`` (the message defines it below 1e9: a driver that puts the
    seconds there too would move the stamp by seconds)."""
    sec, nanosec = (stamp.sec, stamp.nanosec) if hasattr(stamp, "nanosec") else (stamp.secs, stamp.nsecs)
    if not 0 <= int(nanosec) < 1_000_000_000:
        raise DatasetError(f"{what}: nanosec {int(nanosec):,}; expected 0 to 999,999,999 (the whole seconds go "
                           "in sec)")
    return float(sec) + 1e-9 * float(nanosec)


def frame_name(name: str) -> str:
    """A tf frame name without ROS 1's leading slash."""
    return str(name).lstrip("/")


def transform_matrix(translation: Any, rotation: Any, what: str = "transform") -> F64:
    """T (4, 4) from geometry_msgs Vector3/Point and Quaternion (xyzw); errors name ``what``."""
    q = np.array([rotation.x, rotation.y, rotation.z, rotation.w], np.float64)
    xyz = np.array([translation.x, translation.y, translation.z], np.float64)
    if not (np.isfinite(q).all() and np.isfinite(xyz).all()):
        raise DatasetError(f"{what}: non-finite translation {xyz.tolist()} or quaternion {q.tolist()}")
    if np.abs(xyz).max() > MAX_POSITION_M:
        raise DatasetError(f"{what}: translation {xyz.tolist()}; expected at most {MAX_POSITION_M:.0e} m from the "
                           "origin")
    with np.errstate(over="ignore"):  # a norm past the largest double is inf, refused below
        norm = float(np.hypot.reduce(q))  # hypot: (0, 0, 0, 1e154) does not overflow
    if not norm > 1e-9:
        raise DatasetError(f"{what}: zero quaternion; expected a unit quaternion x y z w")
    if not abs(norm - 1.0) <= QUAT_NORM_TOL:
        raise DatasetError(f"{what}: quaternion {q.tolist()} of norm {norm:.4g}; expected a unit quaternion x y z w "
                           f"(norm within {QUAT_NORM_TOL} of 1, as tf2 takes it)")
    return matrix_from_xyz_quat(xyz, q / norm)


def matrix_from_pose(pose: Any, what: str = "pose") -> F64:
    """T (4, 4) of a geometry_msgs/Pose, or of a Transform (translation, rotation)."""
    if hasattr(pose, "translation"):
        return transform_matrix(pose.translation, pose.rotation, what)
    return transform_matrix(pose.position, pose.orientation, what)


def covariance_matrix(values: Iterable[float], what: str = "covariance") -> F64:
    """The (6, 6) row-major covariance of a PoseWithCovariance; finite and symmetric, or an error."""
    cov = np.asarray(list(values), np.float64)
    if cov.size != 36 or not np.isfinite(cov).all():
        raise DatasetError(f"{what}: expected 36 finite values, got {cov.size}")
    cov = cov.reshape(6, 6)
    if not np.allclose(cov, cov.T, atol=1e-9) or np.any(np.diag(cov) < 0):
        raise DatasetError(f"{what}: expected a symmetric matrix with a diagonal >= 0")
    return cov


def depth_from_image(msg: Any, what: str, intrinsics: Intrinsics | None = None) -> F32:
    """Depth (h, w) float32 metres of a sensor_msgs/Image: 16UC1/mono16 millimetres or 32FC1 metres; with
    ``intrinsics``, an image of another size is refused from its header, before it is decoded."""
    encoding = str(msg.encoding).lower()
    dtype: np.dtype[Any]
    if encoding in ("16uc1", "mono16"):
        dtype, scale = np.dtype(np.uint16), 1.0 / _MM
    elif encoding == "32fc1":
        dtype, scale = np.dtype(np.float32), 1.0
    else:
        raise DatasetError(f"{what}: depth encoding {msg.encoding!r}; expected 16UC1 (mm) or 32FC1 (m)")
    raw = _pixels(msg, dtype.newbyteorder(">" if msg.is_bigendian else "<"), 1, what, intrinsics)
    depth = raw.astype(np.float32) * np.float32(scale)
    depth[~np.isfinite(depth) | (depth < 0)] = 0.0  # NaN, inf and negative mean "no reading"
    return depth


def rgb_from_image(msg: Any, what: str, intrinsics: Intrinsics | None = None) -> U8:
    """Colour (h, w, 3) uint8 RGB of a sensor_msgs/Image in rgb8, bgr8, rgba8, bgra8 or mono8 (``intrinsics``:
    as depth_from_image)."""
    encoding = str(msg.encoding).lower()
    channels = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc3": 3}
    if encoding not in channels:
        raise DatasetError(f"{what}: colour encoding {msg.encoding!r}; expected rgb8, bgr8, rgba8, bgra8 or mono8")
    raw = _pixels(msg, np.dtype(np.uint8), channels[encoding], what, intrinsics)
    if encoding == "mono8":
        return np.ascontiguousarray(np.repeat(raw[:, :, None], 3, axis=2))
    rgb = raw[:, :, :3]
    if encoding in ("bgr8", "bgra8", "8uc3"):  # OpenCV's 8UC3 is BGR
        rgb = rgb[:, :, ::-1]
    return np.ascontiguousarray(rgb)


def _pixels(msg: Any, dtype: np.dtype[Any], channels: int, what: str, intrinsics: Intrinsics | None) -> np.ndarray:
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if intrinsics is not None:  # from the header, before a pixel is copied
        intrinsics.check_image((h, w), what)
    row = w * channels * dtype.itemsize
    try:  # bytes, rclpy's array.array, rosbags' ndarray: no copy
        data = np.frombuffer(memoryview(msg.data).cast("B"), np.uint8)
    except (TypeError, ValueError):
        data = np.asarray(msg.data, np.uint8).ravel()
    if h < 1 or w < 1 or step < row or data.size < step * (h - 1) + row:
        raise DatasetError(f"{what}: image data of {data.size} bytes does not hold {w}x{h} pixels (step {step})")
    rows = np.lib.stride_tricks.as_strided(data, (h, row), (step, 1))
    pixels = np.ascontiguousarray(rows).view(dtype).reshape(h, w, channels)
    return pixels[:, :, 0] if channels == 1 else pixels


def intrinsics_from_camera_info(msg: Any, what: str) -> Intrinsics:
    """Pinhole intrinsics of the images a sensor_msgs/CameraInfo describes: its K matrix, with its binning
    and region of interest applied as image_geometry applies them (K is the full sensor's; a binned or
    cropped image has fewer pixels); distortion is not modelled (see distortion_ignored)."""
    K = np.asarray(msg.k if hasattr(msg, "k") else msg.K, np.float64).reshape(-1)  # ROS 2 k, ROS 1 K
    if K.size != 9:
        raise DatasetError(f"{what}: CameraInfo K of {K.size} values; expected a 3x3 pinhole matrix")
    bx, by = max(1, int(msg.binning_x)), max(1, int(msg.binning_y))
    width, height = int(msg.width), int(msg.height)
    roi = msg.roi
    x0, y0, w, h = int(roi.x_offset), int(roi.y_offset), int(roi.width), int(roi.height)
    if w == 0 or h == 0:  # all zeros: the full resolution
        x0, y0, w, h = 0, 0, width, height
    elif x0 + w > width or y0 + h > height:
        raise DatasetError(f"{what}: CameraInfo roi {w}x{h} at ({x0}, {y0}) lies outside its {width}x{height} "
                           "image; expected a window of the full-resolution image")
    return check_intrinsics(Intrinsics(float(K[0]) / bx, float(K[4]) / by, (float(K[2]) - x0) / bx,
                                       (float(K[5]) - y0) / by, w // bx, h // by), f"{what}: CameraInfo")


def distortion_ignored(msg: Any) -> str | None:
    """What a CameraInfo's non-zero distortion coefficients mean here, in one line, or None: the filter
    projects with K alone, as for rectified images."""
    D = np.asarray(msg.d if hasattr(msg, "d") else msg.D, np.float64).reshape(-1)
    if not np.any(D != 0):
        return None
    shown = ", ".join(f"{v:.3g}" for v in D[:8]) + (", ..." if D.size > 8 else "")
    return (f"its {msg.distortion_model or 'unnamed'} distortion [{shown}] is not modelled: the images are taken "
            "as rectified (pinhole K), so points far from the centre land off by the distortion; subscribe to "
            "the rectified topics (image_rect) where the driver has them")


# ---------------------------------------------------------------------------------------- frame tree


def chain(edges: Mapping[str, tuple[str, F64]], parent: str, child: str) -> F64 | None:
    """T_parent_child through a tree given as child -> (parent, T_parent_child) (a /tf_static), both
    frames walked up to their common root; None when they share none."""

    def to_root(frame: str) -> dict[str, F64]:
        T, seen = np.eye(4), {frame: np.eye(4)}
        for _ in range(len(edges)):  # bounded: a (malformed) cycle cannot loop forever
            if frame not in edges:
                break
            up, T_up_frame = edges[frame]
            T, frame = T_up_frame @ T, up
            seen[frame] = T  # T_frame_start
        return seen

    up_parent, up_child = to_root(parent), to_root(child)
    common = next((f for f in up_child if f in up_parent), None)
    return None if common is None else np.asarray(invert(up_parent[common]) @ up_child[common])


def map_to_odom(T_map_base: F64, T_odom_base: F64) -> F64:
    """T_map_odom: what a localizer broadcasts so that map -> odom -> base_link lands on its estimate."""
    return np.asarray(T_map_base @ invert(T_odom_base))


# ------------------------------------------------------------------------------------------ builders


def octets(data: np.ndarray, types: Types) -> Any:
    """A uint8[] field's value holding ``data``'s bytes, in the form ``types``' library takes."""
    convert = getattr(types, "octets", None)
    flat = np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    return flat if convert is None else convert(flat)


def stamp_message(t: float, types: Types) -> Any:
    """builtin_interfaces/Time of ``t`` seconds (t >= 0)."""
    sec = int(np.floor(t))
    return types("builtin_interfaces/msg/Time")(sec=sec, nanosec=min(round((t - sec) * 1e9), 999_999_999))


def header(t: float, frame_id: str, types: Types) -> Any:
    return types("std_msgs/msg/Header")(stamp=stamp_message(t, types), frame_id=frame_id)


def pose_message(T: F64, types: Types) -> Any:
    """geometry_msgs/Pose of a transform (4, 4)."""
    return pose_messages(np.asarray(T, np.float64)[None], types)[0]


def pose_messages(T: F64, types: Types) -> list[Any]:
    """geometry_msgs/Pose of each transform (N, 4, 4): the quaternions converted at once (a particle
    cloud of thousands)."""
    from scipy.spatial.transform import Rotation

    T = np.asarray(T, np.float64).reshape(-1, 4, 4)
    if not len(T):
        return []
    quats = Rotation.from_matrix(T[:, :3, :3]).as_quat().tolist()
    positions = T[:, :3, 3].tolist()
    pose, point, quaternion = (types(f"geometry_msgs/msg/{n}") for n in ("Pose", "Point", "Quaternion"))
    return [pose(position=point(x=x, y=y, z=z), orientation=quaternion(x=qx, y=qy, z=qz, w=qw))
            for (x, y, z), (qx, qy, qz, qw) in zip(positions, quats, strict=True)]


def transform_message(T: F64, types: Types) -> Any:
    """geometry_msgs/Transform of a transform (4, 4)."""
    xyz, q = xyz_quat_from_matrix(np.asarray(T, np.float64))
    return types("geometry_msgs/msg/Transform")(
        translation=types("geometry_msgs/msg/Vector3")(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
        rotation=types("geometry_msgs/msg/Quaternion")(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])))


def pose_with_covariance(t: float, frame_id: str, T: F64, covariance: F64, types: Types) -> Any:
    """geometry_msgs/PoseWithCovarianceStamped: the estimate with its (6, 6) covariance (x, y, z, roll,
    pitch, yaw; m², rad²), as /amcl_pose carries it."""
    cov = np.ascontiguousarray(covariance, np.float64).reshape(36)  # float64[36]: rclpy and rosbags take ndarray
    return types(POSE_WITH_COVARIANCE)(
        header=header(t, frame_id, types),
        pose=types("geometry_msgs/msg/PoseWithCovariance")(pose=pose_message(T, types),
                                                           covariance=cov))


def tf_message(transforms: Iterable[tuple[float, str, str, F64]], types: Types) -> Any:
    """tf2_msgs/TFMessage of (stamp, parent, child, T_parent_child) entries."""
    return types(TF_MESSAGE)(transforms=[
        types("geometry_msgs/msg/TransformStamped")(header=header(t, parent, types), child_frame_id=child,
                                                    transform=transform_message(T, types))
        for t, parent, child, T in transforms])


def particle_cloud(t: float, frame_id: str, poses: F64, weights: F64, types: Types, type_name: str) -> Any:
    """The particles (N, 4, 4) as nav2_msgs/ParticleCloud (with weights) or geometry_msgs/PoseArray."""
    messages = pose_messages(poses, types)
    if type_name == PARTICLE_CLOUD:
        particle = types("nav2_msgs/msg/Particle")
        return types(PARTICLE_CLOUD)(header=header(t, frame_id, types), particles=[
            particle(pose=pose, weight=w) for pose, w in zip(messages, np.asarray(weights, float).tolist(), strict=True)])
    return types(POSE_ARRAY)(header=header(t, frame_id, types), poses=messages)


def image_message(t: float, frame_id: str, array: np.ndarray, types: Types) -> Any:
    """sensor_msgs/Image of float32 depth (32FC1 metres), uint16 depth (16UC1 mm) or uint8 RGB (rgb8)."""
    if array.ndim == 2 and array.dtype in (np.float32, np.uint16):
        encoding = "32FC1" if array.dtype == np.float32 else "16UC1"
    elif array.dtype == np.uint8 and array.ndim == 3 and array.shape[2] == 3:
        encoding = "rgb8"
    else:
        raise DatasetError(f"image: expected float32 or uint16 (h, w) depth or uint8 (h, w, 3) colour, got "
                           f"{array.dtype} {array.shape}")
    data = np.ascontiguousarray(array)
    return types(IMAGE)(header=header(t, frame_id, types), height=array.shape[0], width=array.shape[1],
                        encoding=encoding, is_bigendian=0, step=data.strides[0], data=octets(data, types))


def camera_info_message(t: float, frame_id: str, k: Intrinsics, types: Types) -> Any:
    """sensor_msgs/CameraInfo of pinhole intrinsics without distortion."""
    K = [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]
    P = [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return types(CAMERA_INFO)(header=header(t, frame_id, types), height=k.height, width=k.width,
                              distortion_model="plumb_bob", d=[0.0] * 5, k=K,
                              r=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], p=P, binning_x=0, binning_y=0,
                              roi=types("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0,
                                                                            do_rectify=False))


def point_cloud_message(xyz: F64, rgb: U8, frame_id: str, types: Types) -> Any:
    """sensor_msgs/PointCloud2 of points (n, 3) with colours (n, 3): x, y, z float32 and PCL's packed rgb
    float32, 16 bytes a point (what rviz2 and Foxglove colour by)."""
    n = len(xyz)
    colours = np.asarray(rgb).astype(np.uint32)
    packed = ((colours[:, 0] << 16) | (colours[:, 1] << 8) | colours[:, 2]).astype(np.uint32)
    data = np.empty((n, 4), np.float32)
    data[:, :3] = xyz
    data[:, 3] = packed.view(np.float32)
    field = types("sensor_msgs/msg/PointField")
    fields = [field(name=name, offset=4 * i, datatype=7, count=1) for i, name in enumerate(("x", "y", "z", "rgb"))]
    return types(POINT_CLOUD)(header=header(0.0, frame_id, types), height=1, width=n, fields=fields,
                              is_bigendian=False, point_step=16, row_step=16 * n, data=octets(data, types), is_dense=True)
