"""ROS 2 message types on DDS, generated from the standard message definitions that ``rosbags`` ships.

A ROS 2 message ``pkg/msg/Name`` travels on DDS as the IDL struct ``pkg::msg::dds_::Name_`` (the rmw
implementations' naming rule), serialised as CDR. Each type here is a ``cyclonedds`` ``IdlStruct``
dataclass built from ``rosbags``' field definitions (ROS 2 Humble), not retyped by hand, so its CDR bytes
are those of ``rosbags.serialize_cdr`` for the same message (tests/ros2 checks every type used).

Byte sequences (``uint8[]``, image and point-cloud data) are Python ``bytes``: CDR-identical to a
sequence of octets, and serialised without a per-element loop.
"""

from __future__ import annotations

import dataclasses
import types
from functools import cache
from typing import Any

import numpy as np

from rgbd_mcl._types import F64
from rgbd_mcl.errors import ConfigError


def require_cyclonedds() -> Any:
    """The cyclonedds module, or a ConfigError naming the extra to install."""
    try:
        import cyclonedds.idl
    except ImportError as error:
        raise ConfigError(f"ROS 2 support needs cyclonedds: pip install 'rgbd-mcl[ros2]' ({error})") from error
    import cyclonedds

    return cyclonedds


@cache
def typestore() -> Any:
    """rosbags' ROS 2 Humble type store: the standard message definitions."""
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError as error:
        raise ConfigError(f"ROS 2 support needs rosbags: pip install 'rgbd-mcl[ros2]' ({error})") from error
    return get_typestore(Stores.ROS2_HUMBLE)


def dds_type_name(name: str) -> str:
    """``geometry_msgs/msg/PointStamped`` -> ``geometry_msgs::msg::dds_::PointStamped_``."""
    pkg, kind, msg = name.split("/")
    return f"{pkg}::{kind}::dds_::{msg}_"


def _field_type(node: tuple[Any, Any]) -> Any:
    import cyclonedds.idl.types as t

    base = {"bool": bool, "byte": t.uint8, "char": t.uint8, "int8": t.int8, "uint8": t.uint8,
            "int16": t.int16, "uint16": t.uint16, "int32": t.int32, "uint32": t.uint32, "int64": t.int64,
            "uint64": t.uint64, "float32": t.float32, "float64": t.float64, "string": str}
    kind, desc = node
    if kind.name == "BASE":
        name, bound = desc
        return t.bounded_str[bound] if name == "string" and bound else base[name]
    if kind.name == "NAME":
        return message_type(desc)
    sub, n = desc
    if kind.name == "ARRAY":
        return t.array[_field_type(sub), n]
    if kind.name == "SEQUENCE":
        return t.sequence[_field_type(sub), n] if n else t.sequence[_field_type(sub)]
    raise ConfigError(f"ROS 2 field of kind {kind.name} is not supported")


def _default(node: tuple[Any, Any]) -> Any:
    kind, desc = node
    if kind.name == "BASE":
        return {"bool": False, "string": ""}.get(desc[0], 0.0 if desc[0].startswith("float") else 0)
    if kind.name == "NAME":
        cls = message_type(desc)
        return dataclasses.field(default_factory=cls)
    sub, n = desc
    if kind.name == "SEQUENCE" and sub[0].name == "BASE" and sub[1][0] in ("uint8", "byte") and not n:
        return b""
    if kind.name == "ARRAY":
        return dataclasses.field(default_factory=lambda: [_plain_default(sub)] * n)
    return dataclasses.field(default_factory=list)


def _plain_default(node: tuple[Any, Any]) -> Any:
    value = _default(node)
    return value.default_factory() if isinstance(value, dataclasses.Field) else value  # type: ignore[misc]


@cache
def message_type(name: str) -> Any:
    """The cyclonedds IdlStruct class of the ROS 2 message ``name`` (e.g. ``sensor_msgs/msg/Image``);
    every field has a default (zeros, empty), as rclpy's messages do."""
    require_cyclonedds()
    from cyclonedds.idl import IdlStruct

    store = typestore()
    if name not in store.fielddefs:
        raise ConfigError(f"ROS 2 message type {name!r} is not among rosbags' definitions")
    _, fields = store.fielddefs[name]
    if not fields:  # an empty message is one uint8 member on the wire (as rosidl generates it)
        from rosbags.interfaces import Nodetype

        fields = [("structure_needs_at_least_one_member", (Nodetype.BASE, ("uint8", 0)))]
    annotations = {f: _field_type(node) for f, node in fields}
    defaults = {f: _default(node) for f, node in fields}

    def body(ns: dict[str, Any]) -> None:
        ns["__annotations__"] = annotations
        ns.update(defaults)

    cls = dataclasses.dataclass(
        types.new_class(name.rsplit("/", 1)[1] + "_", (IdlStruct,), {"typename": dds_type_name(name)}, body))
    _fast_byte_sequences(cls, [f for f, node in fields if _is_byte_sequence(node)])
    return cls


def _is_byte_sequence(node: tuple[Any, Any]) -> bool:
    kind, desc = node
    return kind.name == "SEQUENCE" and not desc[1] and desc[0][0].name == "BASE" and desc[0][1][0] in ("uint8", "byte")


def _fast_byte_sequences(cls: Any, names: list[str]) -> None:
    """uint8[] fields (image and cloud data) travel as ``bytes``: the same CDR as the sequence of octets
    cyclonedds declares for them, without its per-element pack and unpack (40 ms for one VGA frame)."""
    if not names:
        return
    from cyclonedds.idl._machinery import PlainCdrV2SequenceOfPrimitiveMachine, StructMachine
    from cyclonedds.idl.types import uint8

    class ByteSequence(PlainCdrV2SequenceOfPrimitiveMachine):  # type: ignore[misc]
        def serialize(self, buffer: Any, value: Any, *args: Any, **kwargs: Any) -> None:
            buffer.align(4)
            buffer.write("I", 4, len(value))
            buffer.write_bytes(bytes(value))

        def deserialize(self, buffer: Any, *args: Any, **kwargs: Any) -> bytes:
            buffer.align(4)
            return bytes(buffer.read_bytes(buffer.read("I", 4)))

        def default_initialize(self) -> bytes:
            return b""

    cls.__idl__.populate()
    for machine in (cls.__idl__.v1_machine, cls.__idl__.v2_machine):
        if not isinstance(machine, StructMachine):
            raise ConfigError(f"{cls.__name__}: unexpected cyclonedds machine {type(machine).__name__}")
        for field_name in names:
            machine.members_machines[field_name] = ByteSequence(uint8)


def make(type_name: str, /, **fields: Any) -> Any:
    """A message of type ``type_name`` with ``fields`` set (the rest default)."""
    return message_type(type_name)(**fields)


# ------------------------------------------------------------------------------------ value conversions


def stamp_message(t: float) -> Any:
    """builtin_interfaces/Time of ``t`` seconds."""
    sec = int(np.floor(t))
    return make("builtin_interfaces/msg/Time", sec=sec, nanosec=min(round((t - sec) * 1e9), 999_999_999))


def stamp_seconds(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def header(t: float, frame_id: str) -> Any:
    return make("std_msgs/msg/Header", stamp=stamp_message(t), frame_id=frame_id)


def pose_message(T: F64) -> Any:
    """geometry_msgs/Pose of a transform (4, 4)."""
    from rgbd_mcl.geometry import xyz_quat_from_matrix

    xyz, q = xyz_quat_from_matrix(np.asarray(T, np.float64))
    return make("geometry_msgs/msg/Pose", position=make("geometry_msgs/msg/Point", x=float(xyz[0]), y=float(xyz[1]),
                                                        z=float(xyz[2])),
                orientation=make("geometry_msgs/msg/Quaternion", x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                 w=float(q[3])))


def transform_message(T: F64) -> Any:
    """geometry_msgs/Transform of a transform (4, 4)."""
    pose = pose_message(T)
    p = pose.position
    return make("geometry_msgs/msg/Transform", translation=make("geometry_msgs/msg/Vector3", x=p.x, y=p.y, z=p.z),
                rotation=pose.orientation)


def matrix_from_pose(pose: Any) -> F64:
    """T (4, 4) of a geometry_msgs/Pose (or Transform: translation/rotation)."""
    from rgbd_mcl.datasets.rosbag import transform_matrix

    if hasattr(pose, "translation"):
        return transform_matrix(pose.translation, pose.rotation)
    return transform_matrix(pose.position, pose.orientation)
