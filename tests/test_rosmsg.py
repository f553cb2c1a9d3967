"""Message conversions with known answers, on rosbags' message classes (an independent implementation
of the ROS 2 types; the node's rclpy classes take the same calls, tests/ros2/test_interop.py)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("rosbags")

from rosbags.typesys import Stores, get_typestore

from rgbd_mcl import rosmsg
from rgbd_mcl.camera import Intrinsics
from rgbd_mcl.errors import DatasetError
from rgbd_mcl.geometry import invert

STORE = get_typestore(Stores.ROS2_HUMBLE)


def types(name: str):
    return STORE.types[name]


def pose(xyz, rpy_deg) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy_deg, degrees=True).as_matrix()
    T[:3, 3] = xyz
    return T


def test_map_to_odom_from_a_known_map_to_base_and_odom_to_base() -> None:
    T_map_base = pose([2.0, 1.0, 0.0], [0, 0, 90])
    T_odom_base = pose([1.0, 0.0, 0.0], [0, 0, 0])
    T_map_odom = rosmsg.map_to_odom(T_map_base, T_odom_base)
    # odom's origin lies 1 m behind the base along its heading (+y in the map): at (2, 0)
    np.testing.assert_allclose(T_map_odom[:3, 3], [2.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(T_map_odom @ T_odom_base, T_map_base, atol=1e-12)


def test_the_camera_chain_from_tf_static_with_a_mounted_camera() -> None:
    T_base_mast = pose([0.1, 0.0, 0.5], [0, 0, 30])
    T_mast_optical = pose([0.0, 0.05, 0.1], [-90, 0, -90])
    edges = {"mast": ("base_link", T_base_mast), "camera_optical": ("mast", T_mast_optical)}
    np.testing.assert_allclose(rosmsg.chain(edges, "base_link", "camera_optical"), T_base_mast @ T_mast_optical,
                               atol=1e-12)
    np.testing.assert_allclose(rosmsg.chain(edges, "camera_optical", "base_link"),
                               invert(T_base_mast @ T_mast_optical), atol=1e-12)
    assert rosmsg.chain(edges, "base_link", "elsewhere") is None


def test_poses_round_trip_through_messages_and_cdr() -> None:
    T = pose([0.3, -1.2, 0.05], [2, -3, 170])
    msg = rosmsg.pose_with_covariance(12.25, "map", T, np.diag([1.0, 2, 3, 4, 5, 6]), types)
    back = STORE.deserialize_cdr(STORE.serialize_cdr(msg, rosmsg.POSE_WITH_COVARIANCE), rosmsg.POSE_WITH_COVARIANCE)
    np.testing.assert_allclose(rosmsg.matrix_from_pose(back.pose.pose), T, atol=1e-12)
    assert rosmsg.stamp_seconds(back.header.stamp) == 12.25
    assert np.diag(rosmsg.covariance_matrix(back.pose.covariance)).tolist() == [1, 2, 3, 4, 5, 6]
    cloud = rosmsg.particle_cloud(1.0, "map", np.stack([T, invert(T)]), np.array([0.25, 0.75]), types,
                                  rosmsg.POSE_ARRAY)
    np.testing.assert_allclose(rosmsg.matrix_from_pose(cloud.poses[1]), invert(T), atol=1e-12)


def test_images_decode_in_every_encoding_and_bad_ones_are_refused() -> None:
    depth = np.array([[1.0, 2.5], [0.0, 4.25]], np.float32)
    for array in (depth, np.round(depth * 1000).astype(np.uint16)):
        msg = rosmsg.image_message(0.0, "cam", array, types)
        np.testing.assert_allclose(rosmsg.depth_from_image(msg, "d"), depth)
    rgb = np.arange(12, dtype=np.uint8).reshape(2, 2, 3)
    msg = rosmsg.image_message(0.0, "cam", rgb, types)
    bgr = STORE.types[rosmsg.IMAGE](header=msg.header, height=2, width=2, encoding="bgr8", is_bigendian=0, step=6,
                                    data=rgb[:, :, ::-1].copy().reshape(-1))
    np.testing.assert_array_equal(rosmsg.rgb_from_image(bgr, "c"), rgb)
    with pytest.raises(DatasetError, match="yuv422"):
        rosmsg.depth_from_image(STORE.types[rosmsg.IMAGE](header=msg.header, height=2, width=2, encoding="yuv422",
                                                          is_bigendian=0, step=4, data=np.zeros(8, np.uint8)), "d")
    with pytest.raises(DatasetError, match="does not hold"):
        rosmsg.depth_from_image(STORE.types[rosmsg.IMAGE](header=msg.header, height=4, width=4, encoding="32FC1",
                                                          is_bigendian=0, step=16, data=np.zeros(8, np.uint8)), "d")


def test_camera_info_round_trips_and_zeros_are_refused() -> None:
    k = Intrinsics(525.0, 520.0, 319.5, 239.5, 640, 480)
    assert rosmsg.intrinsics_from_camera_info(rosmsg.camera_info_message(0.0, "cam", k, types), "info") == k
    with pytest.raises(DatasetError, match="positive focal"):
        rosmsg.intrinsics_from_camera_info(STORE.types[rosmsg.CAMERA_INFO](
            header=rosmsg.header(0.0, "", types), height=0, width=0, distortion_model="", d=np.zeros(0),
            k=np.zeros(9), r=np.zeros(9), p=np.zeros(12), binning_x=0, binning_y=0,
            roi=STORE.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                                do_rectify=False)), "info")
    far = Intrinsics(1e300, 1e300, 319.5, 239.5, 640, 480)  # every point on the optical axis
    with pytest.raises(DatasetError, match=r"info: CameraInfo: fx 1e\+300 px gives a .* deg field of view"):
        rosmsg.intrinsics_from_camera_info(rosmsg.camera_info_message(0.0, "cam", far, types), "info")


def test_a_nan_pose_or_an_asymmetric_covariance_is_refused() -> None:
    msg = rosmsg.pose_message(np.eye(4), types)
    bad = STORE.types["geometry_msgs/msg/Pose"](position=STORE.types["geometry_msgs/msg/Point"](x=np.nan, y=0.0, z=0.0),
                                                orientation=msg.orientation)
    with pytest.raises(DatasetError, match="non-finite"):
        rosmsg.matrix_from_pose(bad)
    far = STORE.types["geometry_msgs/msg/Pose"](position=STORE.types["geometry_msgs/msg/Point"](x=1e300, y=0.0, z=0.0),
                                                orientation=msg.orientation)
    with pytest.raises(DatasetError, match=r"odometry: translation \[1e\+300, 0.0, 0.0\]; expected at most 1e\+08 m"):
        rosmsg.matrix_from_pose(far, "odometry")
    cov = np.zeros((6, 6))
    cov[0, 1] = 1.0
    with pytest.raises(DatasetError, match="symmetric"):
        rosmsg.covariance_matrix(cov.ravel())


@pytest.mark.parametrize("scale", [1e-3, 0.5, 1.02, 1e154, 1e300])
def test_a_quaternion_off_unit_length_is_refused_as_tf2_refuses_it(scale: float) -> None:
    """One rule for every quaternion read (TUM files, --init, messages): within QUAT_NORM_TOL of unit length
    it is normalised, else refused with its norm; one whose squared norm overflows is not taken for zero
    (found by tests/datasets/test_rosbag_property.py)."""
    q = Rotation.from_euler("z", 30, degrees=True).as_quat() * scale
    rotation = types("geometry_msgs/msg/Quaternion")(x=q[0], y=q[1], z=q[2], w=q[3])
    translation = types("geometry_msgs/msg/Vector3")(x=1.0, y=2.0, z=3.0)
    with pytest.raises(DatasetError, match=f"odometry: quaternion .* of norm {re.escape(f'{scale:.4g}')}; expected a unit"):
        rosmsg.transform_matrix(translation, rotation, "odometry")


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_a_quaternion_whose_norm_overflows_is_refused_without_a_numpy_warning() -> None:
    """Its norm is past the largest double (a damaged message: tests/datasets/test_rosbag_property.py found
    it); the refusal is the one line, no RuntimeWarning beside it on stderr."""
    rotation = types("geometry_msgs/msg/Quaternion")(x=1.5e308, y=1.5e308, z=0.0, w=0.0)
    with pytest.raises(DatasetError, match="odometry: quaternion .* of norm inf; expected a unit"):
        rosmsg.transform_matrix(types("geometry_msgs/msg/Vector3")(x=1.0, y=2.0, z=3.0), rotation, "odometry")


def test_a_quaternion_printed_with_few_digits_is_normalised() -> None:
    q = np.round(Rotation.from_euler("z", 30, degrees=True).as_quat(), 3) * 1.005
    rotation = types("geometry_msgs/msg/Quaternion")(x=q[0], y=q[1], z=q[2], w=q[3])
    T = rosmsg.transform_matrix(types("geometry_msgs/msg/Vector3")(x=1.0, y=2.0, z=3.0), rotation)
    np.testing.assert_allclose(T[:3, :3], Rotation.from_euler("z", 30, degrees=True).as_matrix(), atol=2e-3)
    assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)


def test_a_stamp_whose_nanoseconds_hold_seconds_is_refused() -> None:
    """builtin_interfaces/Time keeps nanosec below 1e9; 4e9 moved a frame 4 s, past its odometry."""
    stamp = types("builtin_interfaces/msg/Time")(sec=10, nanosec=4_000_000_000)
    with pytest.raises(DatasetError, match=r"^/camera/depth\[3\]: nanosec 4,000,000,000; expected 0 to 999,999,999"):
        rosmsg.stamp_seconds(stamp, "/camera/depth[3]")
    assert rosmsg.stamp_seconds(types("builtin_interfaces/msg/Time")(sec=10, nanosec=999_999_999)) == 10.999999999


def camera_info(k: list[float], width: int, height: int, binning: int = 0, roi: tuple[int, ...] = (0, 0, 0, 0),
                d: tuple[float, ...] = (0.0,) * 5) -> object:
    x, y, w, h = roi
    return STORE.types[rosmsg.CAMERA_INFO](
        header=types("std_msgs/msg/Header")(stamp=types("builtin_interfaces/msg/Time")(sec=0, nanosec=0), frame_id="c"),
        height=height, width=width, distortion_model="plumb_bob", d=np.array(d), k=np.array(k, float),
        r=np.eye(3).ravel(), p=np.zeros(12), binning_x=binning, binning_y=binning,
        roi=STORE.types["sensor_msgs/msg/RegionOfInterest"](x_offset=x, y_offset=y, height=h, width=w, do_rectify=True))


def test_binned_or_cropped_camera_info_gives_the_images_own_intrinsics() -> None:
    """image_geometry's reading: K is the full sensor's; binning divides it, a region of interest moves
    the principal point (its window given in full-resolution pixels)."""
    K = [600.0, 0.0, 320.0, 0.0, 602.0, 240.0, 0.0, 0.0, 1.0]
    assert rosmsg.intrinsics_from_camera_info(camera_info(K, 640, 480), "i") == Intrinsics(600, 602, 320, 240, 640, 480)
    assert rosmsg.intrinsics_from_camera_info(camera_info(K, 640, 480, binning=2), "i") == Intrinsics(
        300, 301, 160, 120, 320, 240)
    assert rosmsg.intrinsics_from_camera_info(camera_info(K, 640, 480, roi=(100, 40, 400, 300)), "i") == Intrinsics(
        600, 602, 220, 200, 400, 300)
    assert rosmsg.intrinsics_from_camera_info(camera_info(K, 640, 480, 2, (100, 40, 400, 300)), "i") == Intrinsics(
        300, 301, 110, 100, 200, 150)
    with pytest.raises(DatasetError, match=r"^i: CameraInfo roi 600x300 at \(100, 40\) lies outside its 640x480 image"):
        rosmsg.intrinsics_from_camera_info(camera_info(K, 640, 480, roi=(100, 40, 600, 300)), "i")


def test_distortion_that_is_not_modelled_is_said() -> None:
    K = [600.0, 0.0, 320.0, 0.0, 602.0, 240.0, 0.0, 0.0, 1.0]
    assert rosmsg.distortion_ignored(camera_info(K, 640, 480)) is None
    said = rosmsg.distortion_ignored(camera_info(K, 640, 480, d=(0.1, -0.25, 0.0, 0.0, 0.01)))
    assert said is not None and said.startswith("its plumb_bob distortion [0.1, -0.25, 0, 0, 0.01] is not modelled")
