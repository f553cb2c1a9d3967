"""ROS bag loader: bags written here with rosbags' own writers (ROS 1 and ROS 2), no binary fixtures."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="the rosbag extra (pip install 'rgbd-mcl[rosbag]') is not installed")

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from rgbd_mcl.datasets import Dataset, detect_kind, open_dataset
from rgbd_mcl.datasets.rosbag import METADATA_LIMIT, RosbagDataset
from rgbd_mcl.errors import DatasetError
from rgbd_mcl.geometry import matrix_from_xyz_rpy

#: Every bag written here has one colour image without depth, which the reader says it leaves out.
pytestmark = pytest.mark.filterwarnings("ignore:.*have no partner within max_dt")

W, H = 6, 4
T0 = 100.0
FX, FY, CX, CY = 50.0, 51.0, 2.5, 1.5
#: base_link -> camera_link -> camera_color_optical_frame, as a RealSense driver publishes them
T_BASE_LINK = matrix_from_xyz_rpy(np.array([0.2, 0.0, 0.5]), np.array([0.0, 0.3, 0.0]))
T_LINK_OPTICAL = matrix_from_xyz_rpy(np.array([0.0, 0.015, 0.0]), np.array([-np.pi / 2, 0.0, -np.pi / 2]))


def depth_mm(i: int) -> np.ndarray:
    d = (1500 + 10 * i + np.arange(W * H).reshape(H, W)).astype(np.uint16)
    d[0, 0] = 0
    return d


def rgb_of(i: int) -> np.ndarray:
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 30 + i, 100, 200
    return rgb


@dataclass
class Bag:
    """What to write: frames' colour and depth encodings, optional extras."""

    ros: int = 1
    frames: int = 4
    depth_encoding: str = "16UC1"
    rgb_encoding: str = "bgr8"
    depth_topic: str = "/camera/aligned_depth_to_color/image_raw"
    rgb_topic: str = "/camera/color/image_raw"
    extra_images: list[str] = field(default_factory=list)
    odometry: bool = True
    tf_static: bool = True
    depth_offset: float = 0.004  # depth stamps lag colour a little, as real drivers' do
    #: edits the (log time, topic, type, message) items before they are written
    retouch: Callable[[list[tuple[float, str, str, Any]]], None] | None = None


class _Msgs:
    """Message constructors over one typestore, hiding the ROS 1 / ROS 2 differences."""

    def __init__(self, ros: int) -> None:
        self.ros = ros
        self.store = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.store.types:  # not in the bundled stores
            self.store.register(
                get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
            )
        self.t = self.store.types

    def header(self, stamp: float, frame: str) -> Any:
        sec = int(stamp)
        time = self.t["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((stamp - sec) * 1e9))
        if self.ros == 1:
            return self.t["std_msgs/msg/Header"](seq=0, stamp=time, frame_id=frame)
        return self.t["std_msgs/msg/Header"](stamp=time, frame_id=frame)

    def image(self, stamp: float, frame: str, pixels: np.ndarray, encoding: str) -> Any:
        data = np.ascontiguousarray(pixels)
        step = data.shape[1] * (data.shape[2] if data.ndim == 3 else 1) * data.itemsize
        return self.t["sensor_msgs/msg/Image"](
            header=self.header(stamp, frame),
            height=data.shape[0],
            width=data.shape[1],
            encoding=encoding,
            is_bigendian=0,
            step=step,
            data=data.view(np.uint8).reshape(-1),
        )

    def camera_info(self, stamp: float, frame: str) -> Any:
        K = np.array([FX, 0, CX, 0, FY, CY, 0, 0, 1], np.float64)
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        names = ("D", "K", "R", "P") if self.ros == 1 else ("d", "k", "r", "p")
        arrays = dict(zip(names, (np.zeros(5), K, np.eye(3).ravel(), np.zeros(12)), strict=True))
        return self.t["sensor_msgs/msg/CameraInfo"](
            header=self.header(stamp, frame),
            height=H,
            width=W,
            distortion_model="plumb_bob",
            **arrays,
            binning_x=0,
            binning_y=0,
            roi=roi,
        )

    def _pose(self, T: np.ndarray) -> Any:
        from scipy.spatial.transform import Rotation

        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        g = self.t
        return g["geometry_msgs/msg/Pose"](
            position=g["geometry_msgs/msg/Point"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
            orientation=g["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )

    def odometry(self, stamp: float, T: np.ndarray) -> Any:
        g = self.t
        zero = g["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        twist = g["geometry_msgs/msg/TwistWithCovariance"](
            twist=g["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=np.zeros(36)
        )
        return g["nav_msgs/msg/Odometry"](
            header=self.header(stamp, "odom"),
            child_frame_id="base_link",
            pose=g["geometry_msgs/msg/PoseWithCovariance"](pose=self._pose(T), covariance=np.zeros(36)),
            twist=twist,
        )

    def tf(self, stamp: float, edges: list[tuple[str, str, np.ndarray]]) -> Any:
        g = self.t
        out = []
        for parent, child, T in edges:
            p = self._pose(T)
            tr = g["geometry_msgs/msg/Transform"](
                translation=g["geometry_msgs/msg/Vector3"](x=p.position.x, y=p.position.y, z=p.position.z),
                rotation=p.orientation,
            )
            out.append(
                g["geometry_msgs/msg/TransformStamped"](
                    header=self.header(stamp, parent), child_frame_id=child, transform=tr
                )
            )
        return g["tf2_msgs/msg/TFMessage"](transforms=out)


def odom_pose(t: float) -> np.ndarray:
    """The base moving along x at 1 m/s and turning at 0.5 rad/s."""
    return matrix_from_xyz_rpy(np.array([t - T0, 0.1, 0.0]), np.array([0.0, 0.0, 0.5 * (t - T0)]))


def write_bag(path: Path, spec: Bag) -> Path:
    msgs = _Msgs(spec.ros)
    store = msgs.store
    if spec.ros == 1:
        from rosbags.rosbag1 import Writer as Writer1

        writer: Any = Writer1(path)
        serialize = store.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer as Writer2

        writer = Writer2(path, version=9)
        serialize = store.serialize_cdr
    items: list[tuple[float, str, str, Any]] = []
    optical = "camera_color_optical_frame"
    for i in range(spec.frames):
        t = T0 + 0.1 * i
        pixels = depth_mm(i) if spec.depth_encoding == "16UC1" else depth_mm(i).astype(np.float32) / 1000.0
        items.append(
            (
                t + spec.depth_offset,
                spec.depth_topic,
                "sensor_msgs/msg/Image",
                msgs.image(t + spec.depth_offset, optical, pixels, spec.depth_encoding),
            )
        )
        rgb = rgb_of(i)[..., ::-1] if spec.rgb_encoding == "bgr8" else rgb_of(i)
        items.append(
            (t, spec.rgb_topic, "sensor_msgs/msg/Image", msgs.image(t, optical, rgb, spec.rgb_encoding))
        )
        items.append(
            (
                t,
                spec.rgb_topic.rsplit("/", 1)[0] + "/camera_info",
                "sensor_msgs/msg/CameraInfo",
                msgs.camera_info(t, optical),
            )
        )
        for topic in spec.extra_images:
            items.append((t, topic, "sensor_msgs/msg/Image", msgs.image(t, optical, depth_mm(i), "16UC1")))
    # one colour image with no depth partner: it must be left out
    items.append(
        (
            T0 + 0.1 * spec.frames,
            spec.rgb_topic,
            "sensor_msgs/msg/Image",
            msgs.image(T0 + 0.1 * spec.frames, optical, rgb_of(0), "rgb8"),
        )
    )
    if spec.odometry:
        for k in range(-1, 10 * spec.frames + 2):
            t = T0 + 0.01 * 3 * k  # 33 Hz, not aligned with the frames: they are interpolated
            items.append((t, "/odom", "nav_msgs/msg/Odometry", msgs.odometry(t, odom_pose(t))))
    if spec.tf_static:
        items.append(
            (
                T0 - 1.0,
                "/tf_static",
                "tf2_msgs/msg/TFMessage",
                msgs.tf(
                    T0 - 1.0,
                    [("base_link", "camera_link", T_BASE_LINK), ("/camera_link", optical, T_LINK_OPTICAL)],
                ),
            )
        )
    if spec.retouch is not None:
        spec.retouch(items)
    items.sort(key=lambda item: item[0])
    with writer:
        conns: dict[str, Any] = {}
        for _, topic, msgtype, _msg in items:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
        for t, topic, msgtype, msg in items:
            writer.write(conns[topic], round(t * 1e9), serialize(msg, msgtype))
    return path


def bag_path(tmp_path: Path, ros: int) -> Path:
    return tmp_path / ("run.bag" if ros == 1 else "run2")


@pytest.mark.parametrize(
    ("ros", "depth_encoding", "rgb_encoding"), [(1, "16UC1", "bgr8"), (2, "32FC1", "rgb8")]
)
def test_reads_frames_intrinsics_odometry_and_static_mount(
    tmp_path: Path, ros: int, depth_encoding: str, rgb_encoding: str
) -> None:
    path = write_bag(
        bag_path(tmp_path, ros), Bag(ros=ros, depth_encoding=depth_encoding, rgb_encoding=rgb_encoding)
    )
    assert detect_kind(path) == "rosbag"
    with pytest.warns(UserWarning, match="4 frames: 1 of 5 colour images \\(/camera/color/image_raw\\) and 0 of 4 "
                                         "depth images .* have no partner within max_dt=0.02 s and are left out"):
        ds = open_dataset(path)  # the bag's one colour image without depth
    assert isinstance(ds, RosbagDataset) and isinstance(ds, Dataset)
    assert len(ds) == 4
    np.testing.assert_allclose(ds.timestamps(), T0 + 0.1 * np.arange(4) + 0.004, atol=1e-8)
    k = ds.intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (FX, FY, CX, CY, W, H)
    frames = list(ds.frames())
    assert len(frames) == 4
    for i, f in enumerate(frames):
        assert f.depth.dtype == np.float32 and f.depth.shape == (H, W)
        np.testing.assert_allclose(f.depth, depth_mm(i) / 1000.0, rtol=1e-6)
        np.testing.assert_array_equal(f.rgb, rgb_of(i))
    np.testing.assert_allclose(ds.T_base_camera, T_BASE_LINK @ T_LINK_OPTICAL, atol=1e-9)
    odom = ds.odometry()
    assert odom is not None
    expected = np.stack([odom_pose(t) for t in ds.timestamps()])
    np.testing.assert_allclose(odom[:, :3, 3], expected[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(odom[:, :3, :3], expected[:, :3, :3], atol=1e-6)
    assert ds.groundtruth() is None


@pytest.mark.filterwarnings("ignore:.*have no partner")
def test_a_static_mount_off_the_robot_is_refused_naming_the_bag(tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """A /tf_static that puts the camera 150 m from the base (a metres-for-centimetres slip) was taken as the
    mount; a mount is on the robot."""
    far = T_BASE_LINK.copy()
    far[0, 3] = 150.0
    monkeypatch.setitem(globals(), "T_BASE_LINK", far)
    path = write_bag(bag_path(tmp_path, 2), Bag(ros=2))
    with pytest.raises(DatasetError, match=r"run2: /tf_static: T_base_camera puts the camera 150 m from the "
                                           r"base; expected a mount on the robot, within 100 m"):
        RosbagDataset(path)


def test_ros2_storage_file_opens_its_folder(tmp_path: Path) -> None:
    path = write_bag(bag_path(tmp_path, 2), Bag(ros=2))
    storage = next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
    assert len(RosbagDataset(storage)) == 4


def test_without_odometry_the_camera_is_the_base(tmp_path: Path) -> None:
    ds = RosbagDataset(write_bag(bag_path(tmp_path, 1), Bag(odometry=False, tf_static=False)))
    assert ds.odometry() is None
    np.testing.assert_array_equal(ds.T_base_camera, np.eye(4))


def test_topics_are_chosen_by_type_when_not_the_defaults(tmp_path: Path) -> None:
    spec = Bag(depth_topic="/cam/depth/img", rgb_topic="/cam/color/img")
    ds = RosbagDataset(write_bag(bag_path(tmp_path, 1), spec))
    assert ds.topics.depth == "/cam/depth/img" and ds.topics.rgb == "/cam/color/img"
    assert ds.topics.camera_info == "/cam/color/camera_info"


def test_ambiguous_or_wrong_topics_are_named(tmp_path: Path) -> None:
    spec = Bag(depth_topic="/a/depth/img", rgb_topic="/a/color/img", extra_images=["/b/depth/img"])
    path = write_bag(bag_path(tmp_path, 1), spec)
    with pytest.raises(
        DatasetError, match=r"which topic is the depth .*/a/depth/img, /b/depth/img.*--depth-topic"
    ):
        RosbagDataset(path)
    assert len(RosbagDataset(path, depth_topic="/b/depth/img")) == 4
    with pytest.raises(DatasetError, match="depth topic /nope is not in the bag"):
        RosbagDataset(path, depth_topic="/nope")
    with pytest.raises(DatasetError, match="colour topic /odom is nav_msgs/msg/Odometry"):
        RosbagDataset(path, depth_topic="/b/depth/img", rgb_topic="/odom")


def test_missing_static_chain_to_the_base_is_an_error(tmp_path: Path) -> None:
    path = write_bag(bag_path(tmp_path, 1), Bag(tf_static=False))
    with pytest.raises(DatasetError, match="no /tf_static chain from the base frame 'base_link'"):
        RosbagDataset(path)
    given = np.eye(4)
    given[2, 3] = 0.4
    np.testing.assert_array_equal(RosbagDataset(path, T_base_camera=given).T_base_camera, given)


def test_unsupported_encoding_names_topic_and_message(tmp_path: Path) -> None:
    path = write_bag(bag_path(tmp_path, 2), Bag(ros=2, rgb_encoding="yuv422"))
    ds = RosbagDataset(path)
    with pytest.raises(DatasetError, match=r"/camera/color/image_raw\[0\]: colour encoding 'yuv422'"):
        list(ds.frames())


def test_not_a_bag_is_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / "x.db3").write_bytes(b"")
    with pytest.raises(DatasetError, match="not a ROS bag"):
        RosbagDataset(tmp_path / "x.db3")
    (tmp_path / "broken.bag").write_bytes(b"#ROSBAG V2.0\nnot really")
    with pytest.raises(DatasetError, match="broken.bag"):
        RosbagDataset(tmp_path / "broken.bag")




def test_a_metadata_file_no_bag_has_is_refused_before_rosbags_parses_it(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("# " + "x" * METADATA_LIMIT)  # 300 MB of it: parsed for hours
    with pytest.raises(DatasetError, match=f"metadata.yaml: {METADATA_LIMIT + 2:,} bytes; a bag's metadata is a few"):
        RosbagDataset(bag)


def _topic(items: list[tuple[float, str, str, Any]], topic: str) -> list[Any]:
    return [message for _, name, _, message in items if name == topic]


def test_a_depth_topic_whose_frame_changes_is_refused_naming_the_message(tmp_path: Path) -> None:
    """Frames in another optical frame (another camera, or a mount that changed) were localized with the
    first frame's mount, without a word."""
    def move(items: list[tuple[float, str, str, Any]]) -> None:
        _topic(items, Bag.depth_topic)[2].header.frame_id = "other_optical_frame"

    path = write_bag(bag_path(tmp_path, 2), Bag(ros=2, retouch=move))
    with pytest.raises(DatasetError, match=r"run2:/camera/aligned_depth_to_color/image_raw\[2\]: frame "
                                           r"other_optical_frame; expected camera_color_optical_frame, the frame of "
                                           r"the messages before \(one camera, one mount per topic\)"):
        RosbagDataset(path)


@pytest.mark.parametrize("ros", [1, 2])
def test_names_from_a_damaged_bag_stay_on_one_line(tmp_path: Path, ros: int) -> None:
    """A frame or topic name holding a newline (a damaged byte: the property test found one) is shown
    escaped, so the error stays one line; such a topic is no ROS name, so it is not taken as the depth."""
    def broken(items: list[tuple[float, str, str, Any]]) -> None:
        for transform in _topic(items, "/tf_static")[0].transforms:
            transform.child_frame_id = transform.child_frame_id.replace("camera_link", "camera\nlink")

    with pytest.raises(DatasetError) as frame:
        RosbagDataset(write_bag(bag_path(tmp_path, ros), Bag(ros=ros, retouch=broken)))
    assert "\n" not in str(frame.value) and "'camera\\nlink'" in str(frame.value)
    (tmp_path / "topic").mkdir()
    with pytest.raises(DatasetError) as topic:
        RosbagDataset(write_bag(bag_path(tmp_path / "topic", ros), Bag(ros=ros, depth_topic="/camera/depth\n/image_raw")))
    assert "\n" not in str(topic.value) and "'/camera/depth\\n/image_raw'" in str(topic.value)


def test_a_stamp_out_of_range_names_the_bag_topic_and_message(tmp_path: Path) -> None:
    def late(items: list[tuple[float, str, str, Any]]) -> None:
        _topic(items, Bag.rgb_topic)[1].header.stamp.nanosec = 2_000_000_000

    with pytest.raises(DatasetError, match=r"run2:/camera/color/image_raw\[1\] header stamp: nanosec "
                                           r"2,000,000,000; expected 0 to 999,999,999"):
        RosbagDataset(write_bag(bag_path(tmp_path, 2), Bag(ros=2, retouch=late)))


def test_colour_in_another_frame_and_distortion_are_said(tmp_path: Path) -> None:
    """Depth not registered to colour, and lens distortion, change every point; the reader says so."""
    def unregistered(items: list[tuple[float, str, str, Any]]) -> None:
        for message in _topic(items, Bag.rgb_topic):
            message.header.frame_id = "camera_depth_optical_frame"
        for message in _topic(items, "/camera/color/camera_info"):
            message.d = np.array([0.12, -0.2, 0.0, 0.0, 0.05])

    path = write_bag(bag_path(tmp_path, 2), Bag(ros=2, retouch=unregistered))
    with pytest.warns(UserWarning) as said:
        RosbagDataset(path)
    lines = [str(w.message) for w in said]
    assert any("colour images are in frame camera_depth_optical_frame, depth in camera_color_optical_frame" in line
               for line in lines), lines
    assert any("camera_info: its plumb_bob distortion [0.12, -0.2, 0, 0, 0.05] is not modelled" in line
               for line in lines), lines


def test_binned_images_take_the_binned_intrinsics(tmp_path: Path) -> None:
    """CameraInfo of a 2x2-binned driver holds the full sensor's K and size; the images are half of it."""
    def binned(items: list[tuple[float, str, str, Any]]) -> None:
        for message in _topic(items, "/camera/color/camera_info"):
            message.binning_x = message.binning_y = 2
            message.width, message.height = 2 * W, 2 * H
            message.k = np.array([2 * FX, 0, 2 * CX, 0, 2 * FY, 2 * CY, 0, 0, 1], np.float64)

    ds = RosbagDataset(write_bag(bag_path(tmp_path, 2), Bag(ros=2, retouch=binned)))
    assert tuple(ds.intrinsics) == (FX, FY, CX, CY, W, H)
    assert len(list(ds.frames())) == 4


def test_colour_logged_long_after_its_depth_keeps_only_a_pair_in_memory(tmp_path: Path) -> None:
    """Pairing is by header stamp, reading by log time: a bag whose colour images were all logged after
    its depth images held every depth image until its colour came; it now holds one pair at a time, each topic
    read by a reader of its own."""
    import tracemalloc

    from rosbags.rosbag2 import Writer

    msgs, frames, size = _Msgs(2), 150, (120, 160)
    info = msgs.camera_info(T0, "cam")
    info.height, info.width = size
    info.k = np.array([100.0, 0, 80.0, 0, 100.0, 60.0, 0, 0, 1], np.float64)
    path = tmp_path / "late"
    with Writer(path, version=9) as writer:
        depth = writer.add_connection(Bag.depth_topic, "sensor_msgs/msg/Image", typestore=msgs.store)
        rgb = writer.add_connection(Bag.rgb_topic, "sensor_msgs/msg/Image", typestore=msgs.store)
        cinfo = writer.add_connection("/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", typestore=msgs.store)
        writer.write(cinfo, round(T0 * 1e9), msgs.store.serialize_cdr(info, "sensor_msgs/msg/CameraInfo"))
        for when, connection in ((0.0, depth), (1000.0, rgb)):  # every colour image 1000 s after the depth
            for k in range(frames):
                t = T0 + 0.1 * k
                pixels = np.full(size, k, np.uint16) if connection is depth else np.full((*size, 3), k % 256, np.uint8)
                image = msgs.image(t, "cam", pixels, "16UC1" if connection is depth else "rgb8")
                writer.write(connection, round((t + when) * 1e9), msgs.store.serialize_cdr(image, "sensor_msgs/msg/Image"))
    ds = RosbagDataset(path)
    tracemalloc.start()
    try:
        for k, frame in enumerate(ds.frames()):
            assert frame.depth[0, 0] == pytest.approx(k / 1000.0) and frame.rgb[0, 0, 0] == k % 256
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert k == frames - 1
    one_depth = size[0] * size[1] * 2
    assert peak < frames * one_depth / 3, f"{peak:,} bytes held at the peak ({frames} depth images: {frames * one_depth:,})"


def test_compressed_colour_is_named_as_what_is_not_read(tmp_path: Path) -> None:
    """A bag recorded with image_transport's compressed topics only: the reader said there was no colour
    topic, not why."""
    msgs = _Msgs(2)

    def compressed(items: list[tuple[float, str, str, Any]]) -> None:
        for k, (t, topic, _, message) in enumerate(items):
            if topic == Bag.rgb_topic:
                items[k] = (t, topic + "/compressed", "sensor_msgs/msg/CompressedImage", msgs.t[
                    "sensor_msgs/msg/CompressedImage"](header=message.header, format="jpeg", data=np.zeros(8, np.uint8)))

    with pytest.raises(DatasetError, match=r"cannot tell which topic is the colour .* name it \(--rgb-topic\); its "
                                           r"sensor_msgs/msg/CompressedImage topics \(/camera/color/image_raw/compressed\) "
                                           r"are not read"):
        RosbagDataset(write_bag(bag_path(tmp_path, 2), Bag(ros=2, retouch=compressed)))


def test_a_camera_info_that_changes_is_said(tmp_path: Path) -> None:
    """Only the first CameraInfo is read for the frames; a later one of another camera went unsaid."""
    def zoom(items: list[tuple[float, str, str, Any]]) -> None:
        _topic(items, "/camera/color/camera_info")[2].k = np.array([2 * FX, 0, CX, 0, 2 * FY, CY, 0, 0, 1], np.float64)

    with pytest.warns(UserWarning, match=r"run2:/camera/color/camera_info: message 2 \(of 4\) describes another "
                                         r"camera than the first \(6x4, fx 50\); every frame takes the first's"):
        ds = RosbagDataset(write_bag(bag_path(tmp_path, 2), Bag(ros=2, retouch=zoom)))
    assert ds.intrinsics.fx == FX
