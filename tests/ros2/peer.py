"""An independent ROS 2 process for the interop test: rclpy and the standard messages only, no rgbd_mcl.

It starts the node and the player as a user would (their command lines), then acts as rviz2, nav2 and
`ros2 param` would: finds the node in the graph, lists, reads and sets parameters through the parameter
services, records amcl_pose, /tf and particle_cloud, sends /initialpose and bad messages, calls
reinitialize_global_localization. What it saw goes to a JSON file that the test judges.

    python peer.py CONFIG.json OUT.json
"""

from __future__ import annotations

import ctypes
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

config = json.loads(Path(sys.argv[1]).read_text())
for prefix in config["interface_prefixes"]:  # the generated tf2_msgs and nav2_msgs, as an overlay would add them
    for site in Path(prefix).glob("lib/python3*/site-packages"):
        sys.path.insert(0, str(site))
    for library in sorted(Path(prefix, "lib").glob("lib*.so")):
        ctypes.CDLL(str(library), mode=ctypes.RTLD_GLOBAL)

import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped, TransformStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav2_msgs.msg import ParticleCloud
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_srvs.srv import Empty
from tf2_msgs.msg import TFMessage

rclpy.init()
peer = rclpy.create_node("interop_peer")
# where this process and the node it starts talk: the middleware, and the network interfaces it can see
out: dict = {"log": [], "rmw": rclpy.utilities.get_rmw_implementation_identifier(),
             "interfaces": sorted(name for _, name in socket.if_nameindex())}  # the namespace's, not sysfs's
poses: list[tuple[float, list[float], list[float]]] = []
map_odom: list[tuple[float, list[float]]] = []
clouds: list[tuple[int, float, float]] = []  # particles, spread in x and y (m)


def on_cloud(msg: ParticleCloud) -> None:
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.particles]).reshape(-1, 2)
    clouds.append((len(xy), float(np.ptp(xy[:, 0])) if len(xy) else 0.0, float(np.ptp(xy[:, 1])) if len(xy) else 0.0))


def seconds(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def on_pose(msg: PoseWithCovarianceStamped) -> None:
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    poses.append((seconds(msg.header.stamp), [p.x, p.y, p.z, q.x, q.y, q.z, q.w], list(msg.pose.covariance)))


def on_tf(msg: TFMessage) -> None:
    for tf in msg.transforms:
        if tf.header.frame_id == "map" and tf.child_frame_id == "odom":
            t, r = tf.transform.translation, tf.transform.rotation
            map_odom.append((seconds(tf.header.stamp), [t.x, t.y, t.z, r.x, r.y, r.z, r.w]))


# depth 100: every pose (the node keeps only its newest for late joiners, as nav2_amcl does)
peer.create_subscription(PoseWithCovarianceStamped, "/amcl_pose", on_pose,
                         QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL))
peer.create_subscription(TFMessage, "/tf", on_tf, 100)
peer.create_subscription(ParticleCloud, "/particle_cloud", on_cloud, qos_profile_sensor_data)
map_clouds: list[int] = []
peer.create_subscription(PointCloud2, "/map_cloud", lambda m: map_clouds.append(m.width),
                         QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.TRANSIENT_LOCAL))
initial_pub = peer.create_publisher(PoseWithCovarianceStamped, "/initialpose", 10)
reliable = QoSProfile(depth=30, reliability=ReliabilityPolicy.RELIABLE)
bad_depth_pub = peer.create_publisher(Image, config["depth_topic"], reliable)
other_rgb_pub = peer.create_publisher(Image, config["rgb_topic"], reliable)
bad_info_pub = peer.create_publisher(CameraInfo, config["camera_info_topic"], qos_profile_sensor_data)
tf_pub = peer.create_publisher(TFMessage, "/tf", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))


def spin_for(s: float) -> None:
    end = time.monotonic() + s
    while time.monotonic() < end:
        rclpy.spin_once(peer, timeout_sec=0.02)


def spin_until(done, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if done():
            return True
        rclpy.spin_once(peer, timeout_sec=0.02)
    return done()


def call(client, request, timeout: float = 30.0):
    if not client.wait_for_service(timeout_sec=timeout):
        return None
    future = client.call_async(request)
    spin_until(future.done, timeout)
    return future.result()


def play(*extra: str, mount: str | None = None) -> None:
    """The recording, published through rclpy by `rgbd-mcl ros2 play` (a process of its own), with the
    recording's mount on /tf_static unless told another."""
    player = subprocess.Popen([*config["command"], "ros2", "play", config["recording"], "--reliable",
                               "--discovery-wait", "3.0", "--base-to-camera", mount or config["mount"], *extra],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    spin_until(lambda: player.poll() is not None, 300.0)  # spinning: amcl_pose keeps only the newest sample
    out["log"].append(player.communicate()[0])
    # the node may still be working through a backlog (process_every_frame): wait until it goes quiet
    end = time.monotonic() + 120.0
    while time.monotonic() < end:
        before = len(poses) + len(map_odom)
        spin_for(2.0)
        if len(poses) + len(map_odom) == before:
            break


node = subprocess.Popen([*config["command"], "ros2", "--map", config["map"], "--init", config["init"],
                         "--ros-args", "--params-file", config["params"]],
                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
try:
    # the node in the ROS graph, under its name
    out["in_graph"] = spin_until(lambda: ("rgbd_mcl", "/") in peer.get_node_names_and_namespaces(),
                                 config["start_limit_s"])
    # configured and active: its publishers are up (configure loads the map and compiles the filter)
    out["active"] = spin_until(lambda: peer.count_publishers("/amcl_pose") > 0, config["start_limit_s"])
    # parameters: listed, read, set (a dynamic one), refused (a wrong type; one read at configure)
    listed = call(peer.create_client(ListParameters, "/rgbd_mcl/list_parameters"), ListParameters.Request())
    out["parameters"] = sorted(listed.result.names) if listed else []
    got = call(peer.create_client(GetParameters, "/rgbd_mcl/get_parameters"), GetParameters.Request(names=["points"]))
    out["points"] = got.values[0].integer_value if got else None
    described = call(peer.create_client(DescribeParameters, "/rgbd_mcl/describe_parameters"),
                     DescribeParameters.Request(names=["update_min_d", "max_particles"]))
    out["descriptions"] = [d.description for d in described.descriptors] if described else []
    setter = peer.create_client(SetParameters, "/rgbd_mcl/set_parameters")

    def set_one(name: str, value: ParameterValue) -> tuple[bool, str]:
        result = call(setter, SetParameters.Request(parameters=[Parameter(name=name, value=value)]))
        return (result.results[0].successful, result.results[0].reason) if result else (False, "no reply")

    out["set_dynamic"] = set_one("transform_tolerance", ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                       double_value=config["tolerance"]))
    out["set_wrong_type"] = set_one("points", ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="many"))
    out["set_at_configure"] = set_one("max_particles", ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                                                      integer_value=999))
    out["set_out_of_range"] = set_one("update_min_a", ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                     double_value=-1.0))

    # 1. track the recording from its first pose (32FC1 depth)
    play()
    out["tracked"], out["map_odom"], out["clouds"] = list(poses), list(map_odom), list(clouds)

    # 2. bad messages at the boundary: the node logs them, drops them and goes on
    bad = Image(encoding="yuv422", height=2, width=2, step=4, data=bytes(8))
    bad.header.frame_id = "camera_color_optical_frame"
    for _ in range(3):
        bad_depth_pub.publish(bad)
        bad_info_pub.publish(CameraInfo())  # all zeros
    width, height = config["image_size"]

    def blank_pair(frame: str, sec: int = 0, nanosec: int = 0) -> None:
        """A depth and colour pair of zeros, of the recording's size, in ``frame`` at that stamp."""
        for encoding, pixel, pub in (("32FC1", 4, bad_depth_pub), ("rgb8", 3, other_rgb_pub)):
            image = Image(encoding=encoding, height=height, width=width, step=width * pixel,
                          data=bytes(width * height * pixel))
            image.header.frame_id = frame
            image.header.stamp.sec, image.header.stamp.nanosec = sec, nanosec
            pub.publish(image)

    # a whole pair in another frame than the camera's so far: the filter holds that camera's mount
    blank_pair("base_link", sec=1)
    # stamps with seconds in nanosec, odometry with a quaternion of norm 2, a start spread past --init-sigma's
    # bounds (1 km): each dropped with one line; 2000 odometry samples stamped 1000 s ahead, then the
    # replay from 0 s below: time jumps back, the history is cleared (else it held every place)
    blank_pair("camera_color_optical_frame", nanosec=4_000_000_000)

    def odom_tf(t: float, w: float = 1.0) -> TransformStamped:
        tf = TransformStamped(child_frame_id="base_link")
        tf.header.frame_id = "odom"
        tf.header.stamp.sec, tf.header.stamp.nanosec = int(t), round((t % 1) * 1e9)
        tf.transform.rotation.w = w
        return tf

    tf_pub.publish(TFMessage(transforms=[odom_tf(0.05, w=2.0)]))
    tf_pub.publish(TFMessage(transforms=[odom_tf(1000.0 + 0.001 * k) for k in range(2000)]))
    wide = PoseWithCovarianceStamped()
    wide.header.frame_id = "map"
    wide.pose.pose.position.x, wide.pose.pose.position.y, wide.pose.pose.position.z = config["initialpose"][:3]
    wide.pose.pose.orientation.w = 1.0
    wide.pose.covariance = np.diag([1e6, 1e6, 0.0, 0.0, 0.0, 0.1]).ravel().tolist()
    initial_pub.publish(wide)
    nan_pose = PoseWithCovarianceStamped()
    nan_pose.header.frame_id = "map"
    nan_pose.pose.pose.position.x = float("nan")
    initial_pub.publish(nan_pose)
    spin_for(1.0)

    # 3. /initialpose moves the estimate there: a pose 0.3 m off the truth, then one frame (16UC1 depth)
    poses.clear()
    sent = PoseWithCovarianceStamped()
    sent.header.frame_id = "map"
    x, y, z, qx, qy, qz, qw = config["initialpose"]
    sent.pose.pose.position.x, sent.pose.pose.position.y, sent.pose.pose.position.z = x, y, z
    o = sent.pose.pose.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    cov = np.zeros((6, 6))
    cov[0, 0] = cov[1, 1] = 0.02**2
    cov[5, 5] = np.deg2rad(2.0) ** 2
    sent.pose.covariance = cov.ravel().tolist()
    initial_pub.publish(sent)
    spin_for(1.0)
    play("--frames", "3", "--depth-mm")
    out["after_initialpose"] = list(poses)

    # 4. global localization on request, then the whole recording again (16UC1 depth)
    poses.clear()
    clouds.clear()
    started = time.monotonic()
    out["global_called"] = call(peer.create_client(Empty, "/reinitialize_global_localization"),
                                Empty.Request()) is not None
    out["global_call_s"] = time.monotonic() - started
    spin_for(0.5)
    play("--depth-mm")
    out["after_global"], out["clouds_after_global"] = list(poses), list(clouds)

    # 5. the lifecycle as nav2's lifecycle manager drives it: inactive, the node takes no frames
    get_state = peer.create_client(GetState, "/rgbd_mcl/get_state")
    change = peer.create_client(ChangeState, "/rgbd_mcl/change_state")

    def state() -> str:
        reply = call(get_state, GetState.Request())
        return reply.current_state.label if reply else "no reply"

    def transition(which: int) -> bool:
        reply = call(change, ChangeState.Request(transition=Transition(id=which)))
        return bool(reply and reply.success)

    out["state_before"] = state()
    out["deactivated"] = transition(Transition.TRANSITION_DEACTIVATE)
    out["state_inactive"] = state()
    poses.clear()
    play("--frames", "5")
    out["poses_while_inactive"] = len(poses)
    out["cleaned_up"] = transition(Transition.TRANSITION_CLEANUP)
    out["state_cleaned"] = state()
    out["set_when_unconfigured"] = [set_one(name, ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                                                 integer_value=300))[0]
                                    for name in ("max_particles", "min_particles")]  # a fixed 300
    out["configured"] = transition(Transition.TRANSITION_CONFIGURE)
    out["activated"] = transition(Transition.TRANSITION_ACTIVATE)
    out["state_after"] = state()
    clouds.clear()
    play("--frames", "5")
    out["poses_after_activate"] = len(poses)
    out["clouds_after_reconfigure"] = list(clouds)

    # 6. nav2_amcl's update gate: standing still (thresholds raised at run time) no correction, so no
    # particle cloud, but a pose per frame; request_nomotion_update asks for one correction
    out["gate_raised"] = [set_one("update_min_d", ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                double_value=100.0))[0],
                          set_one("update_min_a", ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                                double_value=3.0))[0]]
    play("--frames", "3")  # the first, a jump back to the recording's start, is corrected
    poses.clear()
    clouds.clear()
    play("--frames", "3")
    out["gated"] = {"poses": len(poses), "clouds": len(clouds)}
    out["nomotion_called"] = call(peer.create_client(Empty, "/request_nomotion_update"), Empty.Request()) is not None
    spin_for(0.5)
    play("--frames", "3")
    out["after_nomotion"] = {"poses": len(poses), "clouds": len(clouds)}
    out["map_cloud_width"] = map_clouds[-1] if map_clouds else None

    # 7. configured again, a global spread and a camera whose mount is the identity: on the floor
    out["reconfigured"] = [transition(t) for t in (Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_CLEANUP,
                                                   Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE)]
    call(peer.create_client(Empty, "/reinitialize_global_localization"), Empty.Request())
    fx, fy, cx, cy = config["intrinsics"]
    distorted = CameraInfo(width=width, height=height, distortion_model="plumb_bob", d=[0.1, -0.2, 0.0, 0.0, 0.01],
                           k=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0])
    distorted.header.frame_id = "camera_color_optical_frame"
    for _ in range(3):  # the first CameraInfo after configure is the one the filter takes
        bad_info_pub.publish(distorted)
        spin_for(0.2)
    play("--frames", "2", mount="0 0 0 0 0 0 1")
    out["node_alive"] = node.poll() is None
except Exception:  # noqa: BLE001  (the test shows it)
    import traceback

    out["peer_error"] = traceback.format_exc()
finally:
    node.send_signal(2)
    try:
        node_out, _ = node.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        node.kill()
        node_out, _ = node.communicate()
    out["node_exit"], out["node_output"] = node.returncode, node_out
    Path(sys.argv[2]).write_text(json.dumps(out))
    peer.destroy_node()
    rclpy.try_shutdown()
