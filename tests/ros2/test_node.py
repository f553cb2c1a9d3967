"""The ROS 2 node end to end on loopback DDS: a recording played as a robot would, the node in its own
process, a subscriber recording what it publishes; its poses equal the offline run's on the same frames.

Every test uses its own ROS_DOMAIN_ID and keeps Cyclone DDS on 127.0.0.1 (unicast discovery)."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from rgbd_mcl.datasets.odometry import OdometryNoise, simulate_odometry
from rgbd_mcl.geometry import xyz_quat_from_matrix
from rgbd_mcl.map.io import read_map, write_map
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.pipeline.localize import localize
from rgbd_mcl.ros2 import messages as m
from rgbd_mcl.ros2.dds import Bus, loopback_config
from rgbd_mcl.ros2.player import play
from rgbd_mcl.trajectory import Trajectory
from tests.builders import FakeRoom, route

FRAMES = 12
CONFIG = FilterConfig(particles=80, points=150, seed=4)


@pytest.fixture()
def domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """A domain of this test's own (other tests may run DDS at the same time), on loopback only."""
    d = 100 + (os.getpid() + int(time.time() * 1000)) % 100
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    monkeypatch.setenv("CYCLONEDDS_URI", loopback_config())
    return d


@pytest.fixture(autouse=True)
def nodes():
    """Kill every node a test started, even when it failed before stopping it."""
    yield
    while Node.started:
        proc = Node.started.pop()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory, room_map: ColorPointMap) -> tuple[Path, FakeRoom, Any]:
    """The ray-cast room's map as a PLY file and a short drive with drifting odometry."""
    folder = tmp_path_factory.mktemp("ros2")
    write_map(folder / "room.ply", room_map)
    poses = route(FRAMES)
    gt = Trajectory(0.1 * np.arange(FRAMES), poses)
    odom = simulate_odometry(gt, OdometryNoise(scale_translation=0.1, drift_rad_per_m=0.1), seed=2).poses
    return folder / "room.ply", FakeRoom(poses, odometry=odom), odom


@pytest.fixture(scope="module")
def offline(recording: tuple[Path, FakeRoom, Any]) -> tuple[Any, float]:
    """The recording localized in this process, before any node starts: it compiles (or loads) the
    kernels the node runs into the shared cache, and its duration sizes the node's start-up limit, so
    a cold or busy machine does not fail the tests. (result, seconds)."""
    from rgbd_mcl.cli.options import parse_pose

    map_path, dataset, odom = recording
    t0 = time.monotonic()
    result = localize(dataset, read_map(map_path), config=CONFIG, odometry=Trajectory(dataset.timestamps(), odom),
                      initial_pose=parse_pose(pose_text(dataset.groundtruth()[0])))
    return result, time.monotonic() - t0


def start_limit_s(offline: tuple[Any, float]) -> float:
    """How long a node may take to say it is ready: its imports and map load, and a compile should the
    cache miss, all slower than the warm-up by the same load."""
    return max(120.0, 5.0 * offline[1])


def stop_limit_s(offline: tuple[Any, float]) -> float:
    """How long Ctrl-C may take to end a node: 2 s, or on a busy machine the warm-up's own time (a node
    that waits out a DDS or thread time-out still fails)."""
    return max(2.0, offline[1])


def pose_text(T: np.ndarray) -> str:
    xyz, q = xyz_quat_from_matrix(T)
    return " ".join(f"{v:.9f}" for v in (*xyz, *q))


class Node:
    """``rgbd-mcl ros2`` in a subprocess; ready once it says so. Always stopped: ``nodes`` (a fixture)
    kills whatever a failing test left running."""

    started: ClassVar[list[subprocess.Popen[str]]] = []

    def __init__(self, params: Path, stats: Path, start_s: float = 120.0) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "rgbd_mcl", "ros2", "--params", str(params),
                                      "--stats", str(stats)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
        Node.started.append(self.proc)
        lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=lambda: [lines.put(line) for line in self.proc.stdout], daemon=True).start()
        deadline = time.time() + start_s
        while time.time() < deadline:
            try:
                if lines.get(timeout=1.0).startswith("ros2: node"):
                    return
            except queue.Empty:
                if self.proc.poll() is not None:
                    break
        self.proc.kill()
        raise AssertionError(f"node did not start: {self.proc.stderr.read()}")

    def stop(self, sig: int = signal.SIGINT) -> tuple[int, float]:
        t0 = time.perf_counter()
        self.proc.send_signal(sig)
        code = self.proc.wait(timeout=60)
        return code, time.perf_counter() - t0


def write_params(path: Path, map_path: Path, **extra: object) -> Path:
    lines = ["rgbd_mcl:", "  ros__parameters:", f"    map: {map_path}", f"    particles: {CONFIG.particles}",
             f"    points: {CONFIG.points}", f"    seed: {CONFIG.seed}", "    image_qos: reliable",
             "    process_every_frame: true", "    odom_wait: 5.0"]
    lines += [f"    {k}: {v!r}" if isinstance(v, str) else f"    {k}: {str(v).lower()}" for k, v in extra.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def record(bus: Bus) -> tuple[list[Any], list[Any]]:
    poses: list[Any] = []
    tfs: list[Any] = []
    bus.reader("/amcl_pose", "geometry_msgs/msg/PoseWithCovarianceStamped", poses.append, "latched")
    bus.reader("/tf", "tf2_msgs/msg/TFMessage", tfs.append, "tf")
    return poses, tfs


def wait_for(items: list[Any], n: int, timeout: float = 60.0) -> None:
    deadline = time.time() + timeout
    while len(items) < n and time.time() < deadline:
        time.sleep(0.05)


def positions(msgs: list[Any]) -> np.ndarray:
    return np.array([[p.pose.pose.position.x, p.pose.pose.position.y, p.pose.pose.position.z] for p in msgs])


def test_the_node_localizes_a_played_recording_as_the_offline_run_does(tmp_path, domain, recording, offline) -> None:
    map_path, dataset, odom = recording
    init = pose_text(dataset.groundtruth()[0])
    node = Node(write_params(tmp_path / "params.yaml", map_path, initial_pose=init), tmp_path / "stats.json",
                start_limit_s(offline))
    with Bus(domain) as bus:
        got, tfs = record(bus)
        time.sleep(1.0)  # discovery
        play(dataset, odom, bus, hz=8.0, image_qos="reliable")
        wait_for(got, FRAMES)
    code, seconds = node.stop()
    assert code == 130 and seconds < stop_limit_s(offline), seconds  # a clean exit on Ctrl-C, promptly
    stats = __import__("json").loads((tmp_path / "stats.json").read_text())
    assert stats["processed"] == FRAMES and stats["dropped_behind"] == 0, stats

    assert len(got) == FRAMES
    np.testing.assert_allclose(positions(got), offline[0].trajectory.poses[:, :3, 3], atol=1e-6)
    assert [m.stamp_seconds(p.header.stamp) for p in got] == pytest.approx(list(dataset.timestamps()), abs=1e-6)
    cov = np.asarray(got[-1].pose.covariance).reshape(6, 6)
    assert cov[0, 0] > 0 and cov[5, 5] > 0 and np.allclose(cov, cov.T)
    # map -> odom composed with the odometry the node used gives its estimate (REP-105)
    map_odom = [tf.transforms[0] for tf in tfs if tf.transforms and tf.transforms[0].child_frame_id == "odom"]
    assert len(map_odom) == FRAMES
    for i, tf in enumerate(map_odom):
        T_map_base = m.matrix_from_pose(tf.transform) @ odom[i]
        np.testing.assert_allclose(T_map_base[:3, 3], positions(got)[i], atol=1e-6)
        assert m.stamp_seconds(tf.header.stamp) == pytest.approx(0.1 * i + 0.1, abs=1e-6)  # transform tolerance
    # the filter beat its odometry
    truth = dataset.groundtruth()[:, :3, 3]
    assert np.linalg.norm(positions(got)[-1, :2] - truth[-1, :2]) < 0.05
    assert np.linalg.norm(odom[-1][:2, 3] - truth[-1, :2]) > 0.05


def test_initialpose_and_a_global_request_reinitialise_the_filter(tmp_path, domain, recording, offline) -> None:
    map_path, dataset, odom = recording
    node = Node(write_params(tmp_path / "params.yaml", map_path), tmp_path / "stats.json", start_limit_s(offline))
    with Bus(domain) as bus:
        got, _ = record(bus)
        cloud: list[Any] = []
        bus.reader("/particle_cloud", "geometry_msgs/msg/PoseArray", cloud.append, "sensor_data")
        initial = bus.writer("/initialpose", "geometry_msgs/msg/PoseWithCovarianceStamped")
        reinit = bus.writer("/reinitialize_global_localization", "std_msgs/msg/Empty")
        time.sleep(1.0)  # discovery: a writer's first sample reaches only readers it has matched
        cov = np.zeros((6, 6))
        cov[0, 0] = cov[1, 1] = 0.05**2
        cov[5, 5] = np.deg2rad(3) ** 2
        T0 = dataset.groundtruth()[0]
        initial.write(m.make("geometry_msgs/msg/PoseWithCovarianceStamped", header=m.header(0.0, "map"),
                             pose=m.make("geometry_msgs/msg/PoseWithCovariance", pose=m.pose_message(T0),
                                         covariance=[float(v) for v in cov.ravel()])))
        time.sleep(0.5)
        play(dataset, odom, bus, hz=8.0, image_qos="reliable", frames=6)
        wait_for(got, 6)
        tracked = positions(got)
        assert len(tracked) == 6
        assert np.linalg.norm(tracked[0, :2] - T0[:2, 3]) < 0.1  # tracking from the pose rviz sent

        # a global request spreads the particles over the map's free floor again
        wait_for(cloud, 6)
        before = len(cloud)
        reinit.write(m.make("std_msgs/msg/Empty"))
        time.sleep(0.5)
        play(dataset, odom, bus, hz=8.0, image_qos="reliable", frames=1)
        wait_for(cloud, before + 1)
    code, _ = node.stop(signal.SIGTERM)
    assert code == 130
    assert len(cloud) == before + 1
    spread = np.array([[p.position.x, p.position.y] for p in cloud[-1].poses])
    assert np.ptp(spread[:, 0]) > 1.0 and np.ptp(spread[:, 1]) > 1.0  # not a tracking cloud any more
