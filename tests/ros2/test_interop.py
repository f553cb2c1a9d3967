"""The node against an independent rclpy process on Fast DDS (ROS 2's default middleware): what rviz2,
nav2 and `ros2 param` would see. Runs wherever rclpy imports (CI installs it from the pip wheels).

All DDS traffic stays inside a private network namespace (``unshare -rn``, loopback with multicast)
where the machine allows one, else on localhost discovery only; the domain id is random."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rgbd_mcl.cli import main
from rgbd_mcl.geometry import invert, matrix_from_xyz_quat
from rgbd_mcl.map.io import read_map
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.kld import KLDConfig
from rgbd_mcl.mcl.motion import MotionNoise
from rgbd_mcl.pipeline.config import LocalizerConfig
from rgbd_mcl.pipeline.localize import localize
from rgbd_mcl.ros2.interfaces import ensure_generated
from rgbd_mcl.trajectory import read_tum
from tests.ros2.netns import isolated, private_network

FRAMES = 30
PARAMS = {"min_particles": 200, "max_particles": 2000, "points": 300, "seed": 3, "image_qos": "reliable",
          "process_every_frame": True, "odom_wait": 5.0, "update_min_d": 0.0, "update_min_a": 0.0}


@pytest.fixture(scope="module")
def export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A `sim export` recording: a ground robot's camera mounted 0.6 m up, wheel odometry, its map."""
    folder = tmp_path_factory.mktemp("interop") / "rec"
    assert main(["sim", "export", str(folder), "--frames", str(FRAMES), "--stride", "4", "--seed", "2", "-q"]) == 0
    return folder


def mount(folder: Path) -> np.ndarray:
    values = np.loadtxt(folder / "base_to_camera.txt", comments="#")
    return matrix_from_xyz_quat(values[:3], values[3:])


def truth(folder: Path) -> np.ndarray:
    """T_map_base of every frame from the export's camera ground truth."""
    return read_tum(folder / "groundtruth.txt").poses @ invert(mount(folder))


@pytest.fixture(scope="module")
def offline(export: Path) -> tuple[np.ndarray, float]:
    """The same recording localized in this process with the node's configuration (it also compiles the
    kernels into the shared cache before any node starts): (T_map_base (n, 4, 4), seconds)."""
    import time

    from rgbd_mcl.datasets.tum import TumRgbd

    t0 = time.monotonic()
    dataset = TumRgbd(export, T_base_camera=mount(export))
    config = FilterConfig(particles=PARAMS["max_particles"], points=PARAMS["points"], seed=PARAMS["seed"],
                          motion=MotionNoise(), adaptive=KLDConfig(PARAMS["min_particles"], PARAMS["max_particles"]))
    result = localize(dataset, read_map(export / "map.ply"), config=LocalizerConfig(config),
                      initial_pose=truth(export)[0])
    return result.trajectory.poses, time.monotonic() - t0


def pose_text(T: np.ndarray) -> str:
    from rgbd_mcl.geometry import xyz_quat_from_matrix

    xyz, q = xyz_quat_from_matrix(T)
    return " ".join(f"{v:.9f}" for v in (*xyz, *q))


@pytest.fixture(scope="module")
def seen(export: Path, offline: tuple[np.ndarray, float], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """What the independent process saw (peer.py), run once for the module's tests."""
    work = tmp_path_factory.mktemp("peer")
    params = work / "params.yaml"
    params.write_text("rgbd_mcl:\n  ros__parameters:\n" + "".join(
        f"    {k}: {str(v).lower() if isinstance(v, bool) else v}\n" for k, v in PARAMS.items()))
    gt = truth(export)
    away = gt[0].copy()
    away[:2, 3] += [0.3, -0.2]
    from rgbd_mcl.geometry import xyz_quat_from_matrix

    xyz, q = xyz_quat_from_matrix(away)
    prefixes = [str(p) for p in (ensure_generated("tf2_msgs"), ensure_generated("nav2_msgs")) if p is not None]
    config = {"command": [sys.executable, "-m", "rgbd_mcl"], "recording": str(export), "map": str(export / "map.ply"),
              "init": pose_text(gt[0]), "params": str(params), "mount": str(export / "base_to_camera.txt"), "initialpose": [*xyz, *q], "tolerance": 0.25,
              "depth_topic": "/camera/depth/image_raw", "camera_info_topic": "/camera/color/camera_info",
              "rgb_topic": "/camera/color/image_raw", "image_size": [160, 120],
              "intrinsics": np.loadtxt(export / "intrinsics.txt", comments="#")[:4].tolist(),
              "interface_prefixes": prefixes, "start_limit_s": max(120.0, 5.0 * offline[1])}
    (work / "config.json").write_text(json.dumps(config))
    command, env = isolated([sys.executable, str(Path(__file__).with_name("peer.py")), str(work / "config.json"),
                             str(work / "out.json")])
    done = subprocess.run(command, check=False, env=env, capture_output=True, text=True, timeout=900)
    assert (work / "out.json").exists(), done.stdout + done.stderr
    out = json.loads((work / "out.json").read_text())
    assert "peer_error" not in out, out["peer_error"] + out["node_output"]
    out["away"] = away
    return out


def matrices(rows: list[list[float]]) -> np.ndarray:
    return np.stack([matrix_from_xyz_quat(np.array(r[:3]), np.array(r[3:7])) for r in rows])


def test_the_node_is_in_the_ros_graph_with_its_parameters(seen: dict[str, Any]) -> None:
    assert seen["rmw"] == "rmw_fastrtps_cpp"  # Fast DDS, ROS 2's default, in both processes (one environment)
    if private_network():
        assert seen["interfaces"] == ["lo"]  # a network namespace of its own: loopback only
    assert seen["in_graph"], seen["node_output"]
    assert {"map", "max_particles", "alpha1", "update_min_d", "transform_tolerance", "initial_pose.x"} <= set(
        seen["parameters"])
    assert seen["points"] == PARAMS["points"]
    assert seen["descriptions"] == ["applies at once", "read when the node is configured"]
    assert seen["set_dynamic"] == [True, ""]
    ok, reason = seen["set_wrong_type"]
    assert not ok and "type" in reason  # rclpy's own refusal
    ok, reason = seen["set_at_configure"]
    assert not ok and "max_particles" in reason and "configured" in reason
    ok, reason = seen["set_out_of_range"]
    assert not ok and "update_min_a" in reason


def test_every_played_frame_gives_an_amcl_pose_equal_to_the_offline_run(seen, export, offline) -> None:
    tracked = seen["tracked"]
    assert len(tracked) >= 0.95 * FRAMES, seen["log"]
    stamps = np.array([t for t, _, _ in tracked])
    frame = np.searchsorted(read_tum(export / "groundtruth.txt").timestamps, stamps - 1e-6)
    np.testing.assert_allclose(read_tum(export / "groundtruth.txt").timestamps[frame], stamps, atol=1e-6)
    T = matrices([p for _, p, _ in tracked])
    # 32FC1 depth carries exactly the floats an offline run reads: the same filter, the same poses
    np.testing.assert_allclose(T[:, :3, 3], offline[0][frame, :3, 3], atol=1e-6)
    gt = truth(export)[frame]
    assert np.max(np.linalg.norm(T[:, :2, 3] - gt[:, :2, 3], axis=1)) < 0.02
    for _, _, cov in tracked:
        C = np.asarray(cov).reshape(6, 6)
        assert np.isfinite(C).all() and np.allclose(C, C.T) and C[0, 0] > 0 and C[5, 5] > 0
    # nav2_msgs/ParticleCloud; KLD sampling has brought the count down from max_particles
    assert seen["clouds"] and PARAMS["min_particles"] <= seen["clouds"][-1][0] < PARAMS["max_particles"]


def test_map_to_odom_on_tf_composes_with_odometry_to_the_truth(seen, export) -> None:
    odom = read_tum(export / "odometry.txt")
    gt = truth(export)
    tfs = seen["map_odom"]
    assert len(tfs) >= 0.95 * FRAMES
    assert len({round(stamp, 6) for stamp, _ in tfs}) == len(tfs)  # one map -> odom per frame
    for stamp, row in tfs:
        i = int(np.argmin(np.abs(odom.timestamps - (stamp - 0.25))))  # stamped transform_tolerance ahead (set to 0.25)
        assert abs(odom.timestamps[i] + 0.25 - stamp) < 1e-6
        T_map_base = matrices([row])[0] @ odom.poses[i]
        assert np.linalg.norm(T_map_base[:2, 3] - gt[i, :2, 3]) < 0.02


def test_bad_messages_are_dropped_and_the_node_keeps_running(seen) -> None:
    assert seen["node_alive"], seen["node_output"]
    log = seen["node_output"]
    assert "yuv422" in log and "CameraInfo" in log and "initialpose" in log, log
    # a pair in base_link after the camera's: taken with the camera's mount, until it was refused
    assert "frame 'base_link'; expected 'camera_color_optical_frame'" in log, log
    assert "dropped /camera/depth/image_raw: header stamp: nanosec 4,000,000,000; expected 0 to 999,999,999" in log, log
    assert "dropped /tf: /tf: quaternion [0.0, 0.0, 0.0, 2.0] of norm 2; expected a unit quaternion" in log, log
    assert "dropped initialpose: initialpose covariance (standard deviations): expected" in log, log
    assert "odometry time jumped back 1e+03 s (a replay restarted?): its history is cleared" in log, log
    assert seen["after_initialpose"], "after 2000 samples from the future no frame found odometry"
    assert "its plumb_bob distortion [0.1, -0.2, 0, 0, 0.01] is not modelled" in log, log
    assert seen["node_exit"] == 130
    assert "Traceback" not in log


def test_a_global_spread_with_the_camera_on_the_floor_is_said(seen) -> None:
    """`localize --global` refuses a run without a mount; the node, which learns the mount from /tf_static,
    says it once: the identity puts the camera on the floor, looking up."""
    assert seen["reconfigured"] == [True] * 4
    said = [line for line in seen["node_output"].splitlines() if "global localization spreads" in line]
    assert len(said) == 1, seen["node_output"]
    assert "the mount base_link -> camera_color_optical_frame is the identity" in said[0]


def test_initialpose_moves_the_estimate_there(seen) -> None:
    after = seen["after_initialpose"]
    assert 1 <= len(after) <= 3
    T = matrices([after[0][1]])[0]
    assert np.linalg.norm(T[:2, 3] - seen["away"][:2, 3]) < 0.1  # the filter starts where it was told


def test_a_global_request_spreads_the_particles_over_the_map(seen) -> None:
    """reinitialize_global_localization (std_srvs/Empty) from the other process: the next cloud holds
    max_particles spread over the apartment's free floor, no longer a tracking cloud. (Converging from
    there takes longer than this 1 m export: issue #21's global-localization target.)"""
    assert seen["global_called"]
    assert len(seen["after_global"]) >= 0.95 * FRAMES
    first = seen["clouds_after_global"][0]
    assert first[0] == PARAMS["max_particles"] and first[1] > 2.0 and first[2] > 2.0, first
    tracking = seen["clouds"][-1]
    assert tracking[1] < 0.5 and tracking[2] < 0.5, tracking


def test_the_lifecycle_transitions_of_a_lifecycle_manager(seen) -> None:
    """change_state and get_state (lifecycle_msgs) from the other process: deactivated, the node takes no
    frames; cleaned up, it takes a parameter it refused while configured; configured and activated again,
    it localizes with it."""
    assert seen["state_before"] == "active"
    assert seen["deactivated"] and seen["state_inactive"] == "inactive"
    assert seen["poses_while_inactive"] == 0
    assert seen["cleaned_up"] and seen["state_cleaned"] == "unconfigured"
    assert seen["set_when_unconfigured"] == [True, True]
    assert seen["configured"] and seen["activated"] and seen["state_after"] == "active"
    assert seen["poses_after_activate"] >= 1
    assert seen["clouds_after_reconfigure"] and {n for n, _, _ in seen["clouds_after_reconfigure"]} == {300}


def test_standing_still_no_correction_unless_asked(seen) -> None:
    """update_min_d / update_min_a (set at run time through the parameter service): frames that moved
    less give a pose (the last map -> odom carrying the odometry) but no correction, hence no particle
    cloud; request_nomotion_update (std_srvs/Empty) makes the next frame correct."""
    assert seen["gate_raised"] == [True, True]
    assert seen["gated"]["poses"] >= 2 and seen["gated"]["clouds"] == 0, seen["gated"]
    assert seen["nomotion_called"]
    assert seen["after_nomotion"]["clouds"] == 1, seen["after_nomotion"]


def test_the_map_is_published_once_for_late_joiners(seen, export) -> None:
    """map_cloud is latched (transient local): the other process, which joined after it was sent, has it."""
    assert seen["map_cloud_width"] == len(read_map(export / "map.ply"))
