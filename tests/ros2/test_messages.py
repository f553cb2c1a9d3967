"""Every ROS 2 message type the node and the player use serialises to the same CDR bytes as rosbags'
ROS 2 serialisation of the same message (filled with non-trivial values), and back."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.ros2 import messages as m
from rgbd_mcl.ros2.dds import dds_topic, domain_id

USED = ["sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/PointCloud2",
        "geometry_msgs/msg/PoseWithCovarianceStamped", "geometry_msgs/msg/PoseArray", "tf2_msgs/msg/TFMessage",
        "nav_msgs/msg/Odometry", "std_msgs/msg/Empty", "rosgraph_msgs/msg/Clock"]


def filled(name: str, counter: itertools.count) -> tuple[object, object]:
    """The same message as a rosbags object and as a cyclonedds one, every field set to distinct values."""
    store = m.typestore()
    _, fields = store.fielddefs[name]
    ros, dds = {}, {}
    for field, (kind, desc) in fields:
        if kind.name == "BASE":
            ros[field] = dds[field] = base_value(desc[0], next(counter))
        elif kind.name == "NAME":
            ros[field], dds[field] = filled(desc, counter)
        else:
            sub, n = desc
            count = n if kind.name == "ARRAY" else 3
            if sub[0].name == "BASE":
                values = [base_value(sub[1][0], next(counter)) for _ in range(count)]
                if sub[1][0] not in ("string", "bool"):  # rosbags holds numeric sequences as numpy arrays
                    dtype = {"uint8": np.uint8, "byte": np.uint8, "char": np.uint8, "float64": np.float64,
                             "float32": np.float32, "int32": np.int32, "uint32": np.uint32}[sub[1][0]]
                    ros[field] = np.array(values, dtype=dtype)
                else:
                    ros[field] = values
                dds[field] = bytes(values) if sub[1][0] in ("uint8", "byte") and kind.name == "SEQUENCE" else values
            else:
                pairs = [filled(sub[1], counter) for _ in range(count)]
                ros[field], dds[field] = [p[0] for p in pairs], [p[1] for p in pairs]
    return store.types[name](**ros), m.make(name, **dds)


def base_value(kind: str, i: int) -> object:
    if kind == "string":
        return f"frame_{i}"
    if kind == "bool":
        return bool(i % 2)
    if kind.startswith("float"):
        return 0.5 + i
    return i % 100


@pytest.mark.parametrize("name", USED)
def test_cdr_bytes_equal_rosbags_ros2_serialisation(name: str) -> None:
    ros, dds = filled(name, itertools.count(1))
    ours = dds.serialize()
    assert ours == bytes(m.typestore().serialize_cdr(ros, name))
    assert type(dds).deserialize(ours) == dds


def test_type_names_follow_the_rmw_rule() -> None:
    assert m.message_type("geometry_msgs/msg/PointStamped").__idl_typename__ == \
        "geometry_msgs::msg::dds_::PointStamped_"
    assert m.dds_type_name("sensor_msgs/msg/Image") == "sensor_msgs::msg::dds_::Image_"


def test_topic_names_and_domain(monkeypatch: pytest.MonkeyPatch) -> None:
    assert dds_topic("/amcl_pose") == "rt/amcl_pose"
    for bad in ("amcl_pose", "/2d", "/a__b", "/a b"):
        with pytest.raises(ConfigError, match="topic"):
            dds_topic(bad)
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert domain_id() == 42
    monkeypatch.setenv("ROS_DOMAIN_ID", "300")
    with pytest.raises(ConfigError, match="ROS_DOMAIN_ID"):
        domain_id()


def test_pose_and_stamp_conversions_round_trip() -> None:
    from rgbd_mcl.geometry import matrix_from_xyz_rpy

    T = np.asarray(matrix_from_xyz_rpy(np.array([1.0, -2.0, 0.3]), np.array([0.1, -0.2, 2.5])))
    np.testing.assert_allclose(m.matrix_from_pose(m.pose_message(T)), T, atol=1e-12)
    np.testing.assert_allclose(m.matrix_from_pose(m.transform_message(T)), T, atol=1e-12)
    assert m.stamp_seconds(m.stamp_message(1765.123456789)) == pytest.approx(1765.123456789, abs=1e-9)
