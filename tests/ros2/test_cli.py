"""`rgbd-mcl ros2` at the command boundary: a bad parameter, map or pose is one line naming it, exit 2,
before the node takes any frame."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rgbd_mcl._limits import max_threads

pytest.importorskip("rclpy")

from rgbd_mcl.map.io import write_map
from tests.ros2.netns import isolated


def run(*args: str) -> subprocess.CompletedProcess[str]:
    command, env = isolated([sys.executable, "-m", "rgbd_mcl", "ros2", *args])
    return subprocess.run(command, check=False, env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(("params", "message"), [
    ("threads: 100000", f"parameter threads: expected a value >= 1 and <= {max_threads()}, got 100000"),
    ("max_particles: many", "parameter max_particles: expected int like 200, got 'many'"),
    ("min_particles: 500", "parameter min_particles: expected <= max_particles (200), got 500"),
    ("set_initial_pose: 'no'", "parameter set_initial_pose: expected bool like False, got 'no'"),
    # rclpy refused it only when subscribing: the node logged the failed transition and spun unconfigured
    ("depth_topic: 'not a topic!'", ("parameter depth_topic: expected a ROS 2 topic name (letters, digits and _ "
                                    "in tokens that do not start with a digit, separated by /), got 'not a topic!'")),
    # the node published odom -> odom on /tf
    ("base_frame_id: odom", ("parameters global_frame_id, odom_frame_id, base_frame_id: expected three different "
                             "frames (REP-105's map, odom, base_link), got map, odom, odom")),
])
def test_a_bad_parameter_is_one_line_and_exit_2(tmp_path: Path, room_map, params: str, message: str) -> None:
    write_map(tmp_path / "room.ply", room_map)
    (tmp_path / "p.yaml").write_text(f"rgbd_mcl:\n  ros__parameters:\n    {params}\n")
    done = run("--map", str(tmp_path / "room.ply"), "--params", str(tmp_path / "p.yaml"), "--duration", "1")
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.strip().splitlines()[-1] == f"rgbd-mcl: error: {message}"
    assert "Traceback" not in done.stderr


def test_a_params_file_given_to_rcl_is_read_as_a_config_file_first(tmp_path: Path, room_map) -> None:
    # rcl's parser keeps the last of a key given twice: the node ran with 200 particles, not 100
    write_map(tmp_path / "room.ply", room_map)
    (tmp_path / "p.yaml").write_text("rgbd_mcl:\n  ros__parameters:\n    max_particles: 100\n    max_particles: 200\n")
    done = run("--map", str(tmp_path / "room.ply"), "--duration", "1", "--ros-args", "--params-file",
               str(tmp_path / "p.yaml"))
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.strip().splitlines()[-1] == (
        f"rgbd-mcl: error: --params-file {tmp_path / 'p.yaml'}: line 4: key 'max_particles' given twice in one mapping")


def test_a_missing_map_or_a_bad_pose_is_refused(tmp_path: Path) -> None:
    done = run("--map", str(tmp_path / "nope.ply"), "--duration", "1")
    assert done.returncode == 2 and done.stderr.strip().splitlines()[-1].endswith("nope.ply: no such map file")
    done = run("--map", str(tmp_path / "nope.ply"), "--init", "1 2 3")
    assert done.returncode == 2 and "--init: expected 7 finite numbers" in done.stderr
    done = run("--params", str(tmp_path / "none.yaml"))
    assert done.returncode == 2 and "none.yaml: no such file; expected a ROS 2 params file" in done.stderr
    done = run("--map", str(tmp_path / "nope.ply"), "--duration", "1e300")  # it ran on, like a hang
    assert done.returncode == 2 and "--duration: expected a finite number > 0 and <= 1e+06, got '1e300'" in done.stderr


def test_a_start_pose_off_the_map_and_unknown_ros_arguments_are_refused(tmp_path: Path, room_map) -> None:
    write_map(tmp_path / "room.ply", room_map)
    # the node started its particles a thousand kilometres from the map and waited for frames
    done = run("--map", str(tmp_path / "room.ply"), "--duration", "1", "--init", "1e6 0 0 0 0 0 1")
    assert done.returncode == 2, done.stdout + done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("rgbd-mcl: error: parameter initial_pose: position (1e+06, 0, 0) lies ") and (
        "m outside the map's bounds" in last), last
    # rclpy's UnknownROSArgsError is no RCLError: it was an internal error
    done = run("--map", str(tmp_path / "room.ply"), "--duration", "1", "--ros-args", "--no-such-flag")
    assert done.returncode == 2, done.stdout + done.stderr
    assert done.stderr.strip().splitlines()[-1].startswith(
        "rgbd-mcl: error: --ros-args: rcl does not know ['--no-such-flag']")
    assert "internal error" not in done.stderr
    done = run("play", str(tmp_path), "--rate", "2", "--hz", "10")  # one pace or the other, not both
    assert done.returncode == 2 and "argument --hz: not allowed with argument --rate" in done.stderr


@pytest.mark.parametrize(("content", "message"), [
    (bytes(range(256)) * 4, "--params {f}: cannot read the configuration"),
    (b"[" * 5000, "--params {f}: the document is nested more than 16 levels"),
    (b"- a list\n- of things\n", "--params {f}: expected a JSON object (or YAML mapping), found list"),
    # YAML that PyYAML reads and rcl does not: its refusal, on one line, without C source locations
    (b"rgbd_mcl:\n  ros__parameters:\n    a: [1, 'x']\n", ("rcl refused them: failed to initialize rcl: "
     "Couldn't parse params file: '--params-file {f}'. Error: Sequence should be of same type")),
], ids=["binary", "deep", "not-a-mapping", "rcl-refuses"])
def test_a_params_file_rcl_or_yaml_cannot_read_is_one_line_and_exit_2(tmp_path: Path, content: bytes,
                                                                          message: str) -> None:
    f = tmp_path / "p.yaml"
    f.write_bytes(content)
    done = run("--params", str(f), "--map", str(tmp_path / "room.ply"))
    assert done.returncode == 2, done.stdout + done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("rgbd-mcl: error: ") and message.format(f=f) in last, last
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr and "parse.c" not in last
