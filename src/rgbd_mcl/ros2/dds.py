"""ROS 2's conventions on plain DDS: topic names, QoS profiles, the domain id, a loopback-only setup.

- A ROS topic ``/amcl_pose`` is the DDS topic ``rt/amcl_pose`` (``rq/``/``rr/`` for service requests
  and replies); its type is ``pkg::msg::dds_::Name_`` (rgbd_mcl.ros2.messages).
- QoS as rclcpp's profiles: the default (reliable, volatile, keep last 10), sensor data (best effort,
  keep last 5), /tf (reliable, keep last 100), /tf_static and latched topics (reliable, transient local,
  keep last 1), all in XCDR1, the representation every ROS 2 rmw uses.
- ``ROS_DOMAIN_ID`` picks the domain (0 when unset), as for any ROS 2 process.

Cyclone DDS reads its configuration from ``CYCLONEDDS_URI``; ``loopback_config()`` gives one that keeps
all traffic on 127.0.0.1 (unicast discovery, no multicast), for tests and trying things on one machine.
"""

from __future__ import annotations

import contextlib
import os
import re
import threading
from collections.abc import Callable
from typing import Any, Self

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.ros2.messages import message_type, require_cyclonedds

#: rclcpp's profiles: (reliable, transient local, history depth).
PROFILES: dict[str, tuple[bool, bool, int]] = {
    "default": (True, False, 10),
    "sensor_data": (False, False, 5),
    "tf": (True, False, 100),
    "latched": (True, True, 1),
    "reliable": (True, False, 30),
}
_NAME = re.compile(r"^(/[A-Za-z][A-Za-z0-9_]*)+$")


def dds_topic(ros_name: str) -> str:
    """``/camera/depth/image_raw`` -> ``rt/camera/depth/image_raw``; names must be absolute ROS names."""
    if not _NAME.match(ros_name) or "__" in ros_name:
        raise ConfigError(f"topic {ros_name!r}: expected an absolute ROS 2 name like /camera/color/image_raw "
                          "(letters, digits and single underscores, each token starting with a letter)")
    return "rt" + ros_name


def domain_id() -> int:
    """ROS_DOMAIN_ID (0 when unset); ROS 2 allows 0..232 (101..232 on some hosts collide with ports)."""
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    if not text.isdigit() or not 0 <= int(text) <= 232:
        raise ConfigError(f"ROS_DOMAIN_ID: expected a whole number 0..232, got {text!r}")
    return int(text)


def loopback_config() -> str:
    """A CYCLONEDDS_URI document that keeps discovery and data on 127.0.0.1 (no multicast)."""
    return ('<CycloneDDS><Domain Id="any"><General><Interfaces><NetworkInterface address="127.0.0.1"/>'
            "</Interfaces><AllowMulticast>false</AllowMulticast></General>"
            # a VGA frame is ~1.2 MB: the default 208 KB socket buffer drops fragments of best-effort images
            '<Internal><SocketReceiveBufferSize min="default" max="4MB"/></Internal><Discovery>'
            "<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>40</MaxAutoParticipantIndex>"
            '<Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>')


def qos(profile: str, ignore_local: bool = False) -> Any:
    """The cyclonedds Qos of one of PROFILES; ``ignore_local`` for a reader that must not receive what
    its own participant writes (the node reads /tf and writes map -> odom on it)."""
    require_cyclonedds()
    from cyclonedds.core import Policy, Qos
    from cyclonedds.util import duration

    reliable, latched, depth = PROFILES[profile]
    policies = [
        Policy.Reliability.Reliable(duration(milliseconds=100)) if reliable else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if latched else Policy.Durability.Volatile,
        Policy.History.KeepLast(depth),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    ]
    if ignore_local:
        policies.append(Policy.IgnoreLocal.Participant)
    return Qos(*policies)


class Bus:
    """One DDS participant with ROS 2 naming: typed writers and readers by ROS topic name and profile.

    Reader callbacks run on Cyclone's listener threads: they must only hand samples on (queue, counter),
    never block or compute.
    """

    def __init__(self, domain: int | None = None) -> None:
        require_cyclonedds()
        from cyclonedds.domain import DomainParticipant

        self.domain = domain_id() if domain is None else domain
        self.participant = DomainParticipant(self.domain)
        self._topics: dict[str, Any] = {}
        self._entities: list[Any] = []
        self._lock = threading.Lock()

    def _topic(self, name: str, type_name: str, profile: str) -> Any:
        from cyclonedds.topic import Topic

        key = dds_topic(name)
        if key not in self._topics:
            self._topics[key] = Topic(self.participant, key, message_type(type_name), qos=qos(profile))
        return self._topics[key]

    def writer(self, name: str, type_name: str, profile: str = "default") -> Any:
        from cyclonedds.pub import DataWriter

        w = DataWriter(self.participant, self._topic(name, type_name, profile), qos=qos(profile))
        self._entities.append(w)
        return w

    def reader(self, name: str, type_name: str, on_sample: Callable[[Any], None], profile: str = "default",
               ignore_local: bool = False) -> Any:
        """A reader calling ``on_sample(message)`` for every sample that arrives (``ignore_local``: but
        not the participant's own)."""
        from cyclonedds.core import Listener
        from cyclonedds.internal import InvalidSample
        from cyclonedds.sub import DataReader

        def available(reader: Any) -> None:
            for sample in reader.take(N=64):
                if not isinstance(sample, InvalidSample):  # a writer leaving: no data
                    on_sample(sample)

        r = DataReader(self.participant, self._topic(name, type_name, profile), qos=qos(profile, ignore_local),
                       listener=Listener(on_data_available=available))
        self._entities.append(r)
        return r

    def close(self) -> None:
        """Delete readers, writers, topics and the participant (nothing stays on the domain)."""
        with self._lock:
            for entity in (*reversed(self._entities), *self._topics.values(), self.participant):
                with contextlib.suppress(Exception):  # already gone: deletion cascades from the participant
                    entity._delete()  # cyclonedds's explicit delete
            self._entities.clear()
            self._topics.clear()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
