"""ROS 2 bags against an independent implementation: Foxglove's mcap-ros2-support (its own CDR encoder and
decoder, the message definitions the ROS 2 wheels install). rosbag2 itself has no pip wheel; its MCAP
storage is what this writes and reads (a folder with metadata.yaml, version 9, as `ros2 bag record -s
mcap` leaves it).

- a bag written by mcap-ros2-support is read by `RosbagDataset` (16UC1 depth, bgr8 colour, CameraInfo,
  nav_msgs/Odometry, /tf_static);
- what `localize --out-bag --out-bag-storage mcap` writes decodes with mcap-ros2-support."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

mcap_ros2 = pytest.importorskip("mcap_ros2")

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

from rgbd_mcl.datasets.rosbag import RosbagDataset
from rgbd_mcl.geometry import xyz_quat_from_matrix
from tests.builders import FakeRoom, route

SHARE = Path(sys.prefix) / "share"
PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
              "int64", "uint64", "string", "wstring"}


def definition(full: str) -> str:
    """The .msg text of ``pkg/msg/Name`` as a ROS 2 install has it (tf2_msgs: the one generated here)."""
    pkg, _, msg = full.split("/")
    roots = [SHARE]
    if pkg == "tf2_msgs":
        from rgbd_mcl.ros2.interfaces import ensure_generated

        prefix = ensure_generated(pkg)
        roots = [prefix / "share"] if prefix is not None else roots
    for root in roots:
        if (root / pkg / "msg" / f"{msg}.msg").exists():
            return (root / pkg / "msg" / f"{msg}.msg").read_text()
    raise FileNotFoundError(full)


def msgdef(name: str) -> str:
    """The ros2msg schema text of ``pkg/msg/Name``: its .msg file, then each dependency's after a
    separator line, as rosbag2 stores it."""
    seen: list[str] = []

    def visit(full: str) -> None:
        if full in seen:
            return
        seen.append(full)
        pkg = full.split("/")[0]
        for line in definition(full).splitlines():
            words = line.split("#")[0].split()
            base = words[0].split("[")[0].split("<")[0] if len(words) >= 2 else ""
            if base and base not in PRIMITIVES and "=" not in line.split("#")[0]:
                dep = base if "/" in base else f"{pkg}/{base}"
                visit(dep if dep.count("/") == 2 else dep.replace("/", "/msg/", 1))

    visit(name)
    parts = [definition(n) for n in seen]
    return parts[0] + "".join(f"\n{'=' * 80}\nMSG: {n}\n{text}" for n, text in zip(seen[1:], parts[1:], strict=True))


def needs_share() -> None:
    if not (SHARE / "sensor_msgs" / "msg" / "Image.msg").exists():
        pytest.skip("the ROS 2 message definitions (ros2 extra) are not installed")


METADATA = """rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration: {{nanoseconds: {duration}}}
  starting_time: {{nanoseconds_since_epoch: {start}}}
  message_count: {count}
  topics_with_message_count:
{topics}
  compression_format: ''
  compression_mode: ''
  relative_file_paths: [bag_0.mcap]
  files:
  - {{path: bag_0.mcap, starting_time: {{nanoseconds_since_epoch: {start}}}, duration: {{nanoseconds: {duration}}}, message_count: {count}}}
  custom_data: ~
  ros_distro: kilted
"""


def stamp(t: float) -> dict[str, int]:
    return {"sec": int(t), "nanosec": round((t - int(t)) * 1e9)}


def pose_dict(T: np.ndarray) -> dict[str, dict[str, float]]:
    xyz, q = xyz_quat_from_matrix(T)
    return {"position": dict(zip("xyz", map(float, xyz), strict=True)),
            "orientation": dict(zip("xyzw", map(float, q), strict=True))}


def test_a_bag_written_by_mcap_ros2_support_is_read(tmp_path: Path) -> None:
    needs_share()
    room = FakeRoom(route(4), odometry=route(4))
    folder = tmp_path / "bag"
    folder.mkdir()
    counts: dict[str, tuple[str, int]] = {}
    times = []
    with open(folder / "bag_0.mcap", "wb") as f:
        writer = Writer(f)
        schemas = {n: writer.register_msgdef(n, msgdef(n)) for n in (
            "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage")}

        def write(topic: str, name: str, message: dict, t: float) -> None:
            writer.write_message(topic, schemas[name], message, log_time=round(t * 1e9), publish_time=round(t * 1e9))
            counts[topic] = (name, counts.get(topic, (name, 0))[1] + 1)
            times.append(round(t * 1e9))

        k = room.intrinsics
        mount = xyz_quat_from_matrix(room.T_base_camera)
        write("/tf_static", "tf2_msgs/msg/TFMessage", {"transforms": [{
            "header": {"stamp": stamp(0.0), "frame_id": "base_link"}, "child_frame_id": "camera_optical",
            "transform": {"translation": dict(zip("xyz", map(float, mount[0]), strict=True)),
                          "rotation": dict(zip("xyzw", map(float, mount[1]), strict=True))}}]}, 0.0)
        depths = []
        for i, (t, frame, T_odom) in enumerate(zip(room.timestamps(), room.frames(), room.odometry(), strict=True)):
            t = float(t) + 1.0
            header = {"stamp": stamp(t), "frame_id": "camera_optical"}
            mm = np.round(np.asarray(frame.depth) * 1000).astype(np.uint16)
            depths.append(mm)
            write("/camera/depth/image_raw", "sensor_msgs/msg/Image", {
                "header": header, "height": k.height, "width": k.width, "encoding": "16UC1", "is_bigendian": 0,
                "step": 2 * k.width, "data": mm.tobytes()}, t)
            write("/camera/color/image_raw", "sensor_msgs/msg/Image", {
                "header": header, "height": k.height, "width": k.width, "encoding": "bgr8", "is_bigendian": 0,
                "step": 3 * k.width, "data": np.ascontiguousarray(frame.rgb[:, :, ::-1]).tobytes()}, t)
            if i == 0:
                write("/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", {
                    "header": header, "height": k.height, "width": k.width, "distortion_model": "plumb_bob",
                    "d": [0.0] * 5, "k": [k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1], "r": [1, 0, 0, 0, 1, 0, 0, 0, 1],
                    "p": [k.fx, 0, k.cx, 0, 0, k.fy, k.cy, 0, 0, 0, 1, 0]}, t)
            for dt in (-0.01, 0.01):  # odometry around each frame: interpolated to the image stamp
                write("/odom", "nav_msgs/msg/Odometry", {
                    "header": {"stamp": stamp(t + dt), "frame_id": "odom"}, "child_frame_id": "base_link",
                    "pose": {"pose": pose_dict(T_odom), "covariance": [0.0] * 36}}, t + dt)
        writer.finish()
    topics = "\n".join(
        f"  - topic_metadata: {{name: {topic}, type: {name}, serialization_format: cdr, offered_qos_profiles: ''}}\n"
        f"    message_count: {n}" for topic, (name, n) in counts.items())
    (folder / "metadata.yaml").write_text(METADATA.format(duration=max(times) - min(times), start=min(times),
                                                          count=sum(n for _, n in counts.values()), topics=topics))

    bag = RosbagDataset(folder)
    assert len(bag) == 4
    assert bag.intrinsics == room.intrinsics
    np.testing.assert_allclose(bag.T_base_camera, room.T_base_camera, atol=1e-9)
    np.testing.assert_allclose(bag.odometry(), room.odometry(), atol=1e-9)
    for frame, mm, expected in zip(bag.frames(), depths, room.frames(), strict=True):
        np.testing.assert_allclose(frame.depth, mm.astype(np.float32) / 1000.0, atol=1e-6)
        np.testing.assert_array_equal(frame.rgb, expected.rgb)  # bgr8 turned back into RGB


def test_out_bag_in_mcap_decodes_with_mcap_ros2_support(tmp_path: Path) -> None:
    from rgbd_mcl.datasets.base import Step
    from rgbd_mcl.mcl.localizer import PoseEstimate
    from rgbd_mcl.pipeline.bag_writer import Ros2BagWriter
    from rgbd_mcl.pipeline.run import Record

    def record_at(t: float, T: np.ndarray) -> Record:
        estimate = PoseEstimate(t, T, np.diag([0.01, 0.01, 0, 0, 0, 0.02]), 3, 300, 0, 1.0, np.zeros(3), {})
        return Record(0, t, T, estimate, {}, 300, float("nan"), float("nan"))

    T_map_base = np.eye(4)
    T_map_base[:3, 3] = [1.0, 2.0, 0.0]
    T_odom_base = np.eye(4)
    T_odom_base[:3, 3] = [0.5, 2.0, 0.0]
    with Ros2BagWriter(tmp_path / "out", storage="mcap", transform_tolerance=0.25) as bag:
        bag.write(record_at(3.5, T_map_base), Step(3.5, T_odom_base, None), np.stack([T_map_base] * 3))
    (path,) = (tmp_path / "out").glob("*.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        got = {channel.topic: msg for _, channel, _, msg in reader.iter_decoded_messages()}
    pose = got["/amcl_pose"].pose
    assert (pose.pose.position.x, pose.pose.position.y) == (1.0, 2.0)
    assert got["/amcl_pose"].header.stamp.sec == 3 and got["/amcl_pose"].header.stamp.nanosec == 500_000_000
    tf = got["/tf"].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id, tf.transform.translation.x) == ("map", "odom", 0.5)
    assert tf.header.stamp.sec == 3 and tf.header.stamp.nanosec == 750_000_000
    assert len(got["/particle_cloud"].poses) == 3
