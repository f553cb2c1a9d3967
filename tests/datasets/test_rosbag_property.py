"""ROS bags whose bytes or messages are damaged: whatever a recording holds, opening and reading it ends
in its frames or in one of the package's own errors, never in another exception or a hang."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rgbd_mcl.datasets import open_dataset
from rgbd_mcl.errors import RgbdMclError

pytest.importorskip("rosbags")

from tests.datasets.test_rosbag import (
    CX,
    CY,
    FX,
    FY,
    T0,
    T_BASE_LINK,
    T_LINK_OPTICAL,
    Bag,
    H,
    W,
    _Msgs,
    depth_mm,
    odom_pose,
    rgb_of,
    write_bag,
)

#: Every bag written here has one colour image without depth, which the reader says it leaves out.
pytestmark = pytest.mark.filterwarnings("ignore:.*have no partner within max_dt")


def read_everything(path: Path) -> None:
    """What a run reads of a bag: its index, intrinsics, mount, odometry and every frame."""
    dataset = open_dataset(path)
    _ = dataset.intrinsics, dataset.T_base_camera, dataset.timestamps()
    dataset.odometry()
    for frame in dataset.frames():
        assert np.isfinite(frame.depth).all() or frame.depth.dtype == np.float32


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    return write_bag(tmp_path_factory.mktemp("bag") / "run.bag", Bag(ros=1, frames=2)).read_bytes()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 255)), min_size=1,
                      max_size=8),
       cut=st.one_of(st.none(), st.floats(0.0, 1.0)))
@example(edits=[(0.259765625, 10)], cut=None)  # a newline in a /tf_static frame name (2026-12-25)
def test_a_ros1_bag_with_damaged_bytes_ends_in_frames_or_a_package_error(tmp_path: Path, pristine: bytes,
                                                                          edits, cut) -> None:
    data = bytearray(pristine)
    for where, value in edits:
        data[int(where * len(data))] = value
    if cut is not None:
        data = data[: int(cut * len(data))]
    path = tmp_path / "damaged.bag"
    path.write_bytes(bytes(data))
    try:
        read_everything(path)
    except RgbdMclError as error:
        assert "\n" not in str(error)


#: Numbers a damaged or hostile message may hold where the reader expects sane ones.
ODD_FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -1.0, 1e308]))
ENCODINGS = st.sampled_from(["16UC1", "32FC1", "rgb8", "bgr8", "mono8", "rgba8", "bgra8", "8UC3", "16UC3", "",
                             "yuv422", "32FC1\x00", "ünïcode"])


@st.composite
def image_fields(draw: st.DrawFn, encoding: str) -> dict[str, object]:
    """An Image's size, step, encoding and data: each the writer's or a hostile one."""
    height = draw(st.sampled_from([H, 0, 1, H + 1, 70_000]))
    width = draw(st.sampled_from([W, 0, 1, W - 1, 70_000]))
    fields: dict[str, object] = {"height": height, "width": width,
                                 "encoding": draw(st.one_of(st.just(encoding), ENCODINGS))}
    if draw(st.booleans()):
        fields["step"] = draw(st.sampled_from([0, 1, W, 2 * W, 3 * W, 4 * W, 2**31]))
    if draw(st.booleans()):
        fields["data"] = np.frombuffer(draw(st.binary(max_size=4 * W * H + 8)), np.uint8)
    return fields


@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_a_ros2_bag_of_hostile_messages_ends_in_frames_or_a_package_error(tmp_path_factory, data) -> None:
    from rosbags.rosbag2 import Writer

    msgs = _Msgs(2)
    depth = msgs.image(T0, "cam", depth_mm(0), "16UC1")
    rgb = msgs.image(T0, "cam", rgb_of(0), "rgb8")
    for message, encoding in ((depth, "16UC1"), (rgb, "rgb8")):
        for key, value in data.draw(image_fields(encoding)).items():
            setattr(message, key, value)
    info = msgs.camera_info(T0, "cam")
    if data.draw(st.booleans()):
        k = np.array([FX, 0, CX, 0, FY, CY, 0, 0, 1], np.float64)
        k[data.draw(st.sampled_from([0, 2, 4, 5, 8]))] = data.draw(ODD_FLOATS)
        info.k = k
    if data.draw(st.booleans()):
        info.height, info.width = data.draw(st.sampled_from([(0, 0), (H, W + 1), (2**31, 2**31)]))
    odometry = msgs.odometry(T0, odom_pose(T0))
    if data.draw(st.booleans()):
        q = odometry.pose.pose.orientation
        q.x, q.y, q.z, q.w = (data.draw(ODD_FLOATS) for _ in range(4))
    later = msgs.odometry(T0 + 0.05, odom_pose(T0 + 0.05))
    path = tmp_path_factory.mktemp("hostile") / "bag"
    mount = msgs.tf(T0 - 1.0, [("base_link", "camera_link", T_BASE_LINK), ("camera_link", "cam", T_LINK_OPTICAL)])
    items = [(T0 - 1.0, "/tf_static", "tf2_msgs/msg/TFMessage", mount),
             (T0 - 0.05, "/odom", "nav_msgs/msg/Odometry", odometry),
             (T0, "/camera/aligned_depth_to_color/image_raw", "sensor_msgs/msg/Image", depth),
             (T0, "/camera/color/image_raw", "sensor_msgs/msg/Image", rgb),
             (T0, "/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", info),
             (T0 + 0.05, "/odom", "nav_msgs/msg/Odometry", later)]
    with Writer(path, version=9) as writer:
        conns = {}
        for _, topic, msgtype, _msg in items:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=msgs.store)
        for t, topic, msgtype, msg in items:
            writer.write(conns[topic], round(t * 1e9), msgs.store.serialize_cdr(msg, msgtype))
    try:
        read_everything(path)
    except RgbdMclError as error:
        assert "\n" not in str(error)
