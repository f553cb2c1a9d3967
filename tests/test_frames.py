"""Extrinsic parsing, up-axis rotation, the planar-start, odometry-motion and depth-agreement checks,
and the heading error about the up axis."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rgbd_mcl import frames
from rgbd_mcl._cache import kernels_compiled
from rgbd_mcl.cli import inputs
from rgbd_mcl.datasets import tum
from rgbd_mcl.datasets.base import checked_mount
from rgbd_mcl.errors import ConfigError, DatasetError
from rgbd_mcl.geometry import camera_mount, matrix_from_planar, matrix_from_xyz_rpy, xyz_quat_from_matrix
from rgbd_mcl.pipeline.checks import (
    check_depth_agreement,
    check_odometry_motion,
    check_planar_start,
    projective_agreement,
)
from rgbd_mcl.pipeline.run import pose_errors
from tests.builders import K, render

MOUNT = camera_mount(0.6, 10.0)


def test_the_cli_name_lists_mirror_the_library() -> None:
    assert inputs.UP_AXES == frames.UP_AXES
    assert inputs.INTRINSICS_PRESETS == tuple(tum.INTRINSICS_PRESETS)
    assert inputs.INTRINSICS_FILES == tum.INTRINSICS_FILES


def test_seven_numbers_a_line_in_a_file_and_a_matrix_give_the_same_mount(tmp_path: Path) -> None:
    xyz, q = xyz_quat_from_matrix(MOUNT)
    text = " ".join(f"{v:.12f}" for v in (*xyz, *q))
    line = tmp_path / "line.txt"
    line.write_text(f"# base_link -> camera\n\n{text}\n")
    matrix = tmp_path / "matrix.txt"
    matrix.write_text("# T_base_camera\n" + "\n".join(" ".join(f"{v:.12f}" for v in row) for row in MOUNT))
    bom = tmp_path / "bom.txt"  # as Notepad saves it
    bom.write_bytes(b"\xef\xbb\xbf" + text.encode() + b"\r\n")
    for source in (text, str(line), str(matrix), str(bom)):
        np.testing.assert_allclose(frames.transform_from_text(source), MOUNT, atol=1e-9)


def test_a_mount_file_is_read_within_a_bound(tmp_path: Path) -> None:
    big = tmp_path / "big.txt"  # read whole and split, 400 MB took minutes and gigabytes
    big.write_text("0 " * frames.MOUNT_FILE_LIMIT)
    with pytest.raises(ConfigError, match=f"--base-to-camera: {big}: over 1,048,576 bytes; expected 7 numbers"):
        frames.transform_from_text(str(big))


@pytest.mark.parametrize("text, message", [
    ("0 0 0.6 0 0 0 2", "unit quaternion qx qy qz qw, got quaternion norm 2"),
    ("nan 0 0.6 0 0 0 1", "got a value that is not finite"),  # said "got norm 1"
    ("0 0 0.6", "rows of [3] numbers"),
    ("no-such-file.txt", "no such file either"),
])
def test_bad_mounts_name_the_option_and_the_layouts(text: str, message: str) -> None:
    with pytest.raises(ConfigError, match="--base-to-camera") as info:
        frames.transform_from_text(text)
    assert message in str(info.value)


def test_a_non_rigid_matrix_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "m.txt"
    path.write_text("2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    with pytest.raises(ConfigError, match="rigid 4x4"):
        frames.transform_from_text(str(path))


@pytest.mark.parametrize("up", frames.UP_AXES)
def test_every_up_axis_is_turned_to_z_by_a_rotation(up: str) -> None:
    R = frames.rotation_to_z_up(up)[:3, :3]
    u = np.zeros(3)
    u["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
    np.testing.assert_allclose(R @ u, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    axis = frames.UpAxis.of(up)
    T = matrix_from_xyz_rpy([1.0, 2.0, 3.0], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(axis.to_map(axis.to_work(T)), T, atol=1e-12)


def test_a_tilted_planar_start_stops_and_names_the_fixes() -> None:
    check_planar_start(matrix_from_planar(1.0, 2.0, 0.5))  # a level base: fine
    hand_held = matrix_from_planar(1.0, 2.0, 0.5) @ MOUNT  # the camera's pose taken for the base's
    with pytest.raises(ConfigError, match="tilted 100 deg") as info:
        check_planar_start(hand_held)
    for fix in ("--state 6dof", "--up", "--base-to-camera"):
        assert fix in str(info.value)


def test_odometry_of_another_frame_or_unit_is_flagged() -> None:
    gt = matrix_from_planar(np.linspace(0, 2, 21), np.zeros(21), np.zeros(21))
    check_odometry_motion(gt, gt)  # the same motion: fine
    with pytest.raises(ConfigError, match="cos 0.00"):
        check_odometry_motion(gt @ MOUNT, gt)  # the camera's odometry for the base's
    mm = gt.copy()
    mm[:, :3, 3] *= 1000.0
    with pytest.raises(ConfigError, match="1000.00x as far"):
        check_odometry_motion(mm, gt)
    longer = gt.copy()
    longer[:, :3, 3] *= 1.4
    with pytest.warns(UserWarning, match="1.40x as far"):
        check_odometry_motion(longer, gt)


def test_depths_at_the_wrong_scale_disagree_and_the_hint_names_the_right_one() -> None:
    from rgbd_mcl.camera import backproject_image
    from rgbd_mcl.geometry import invert
    from tests.builders import T_BC, route

    poses = route(25) @ T_BC
    a, b = poses[0], poses[-1]
    assert np.linalg.norm(b[:3, 3] - a[:3, 3]) > 0.15
    depth_a, _ = render(a)
    depth_b, _ = render(b)
    points_b = backproject_image(depth_b.astype(np.float32), K, 4)[0].astype(np.float64)
    T_a_b = invert(a) @ b
    assert projective_agreement(depth_a, points_b, T_a_b, K) > 0.8
    check_depth_agreement(depth_a, points_b, T_a_b, K, 5000.0, "frames")  # the right scale: fine
    with pytest.raises(ConfigError, match=r"--depth-scale 5000\)"):
        # millimetre PNGs read at 1000 when they hold 5000 per metre: depths 5x too long
        check_depth_agreement(5 * depth_a, 5 * points_b, T_a_b, K, 1000.0, "frames")


def test_yaw_error_is_the_error_about_the_up_axis_not_the_whole_rotation() -> None:
    T_true = matrix_from_xyz_rpy([0.0, 0.0, 0.0], [0.0, 0.0, 0.3])
    pitched = matrix_from_xyz_rpy([0.0, 0.0, 0.0], [0.0, np.deg2rad(8.0), 0.3])
    _, yaw = pose_errors(pitched, T_true, planar=False)
    assert yaw == pytest.approx(0.0, abs=1e-6)
    turned = matrix_from_xyz_rpy([0.0, 0.0, 0.0], [0.0, np.deg2rad(8.0), 0.3 + np.deg2rad(5.0)])
    _, yaw = pose_errors(turned, T_true, planar=False)
    assert yaw == pytest.approx(5.0, abs=0.1)


def test_errors_in_the_camera_frame_see_the_lever_arm() -> None:
    T_true = matrix_from_planar(1.0, 1.0, 0.0)
    T_est = matrix_from_planar(1.0, 1.0, np.deg2rad(10.0))  # same base position, heading 10 deg off
    assert pose_errors(T_est, T_true, planar=True)[0] == pytest.approx(0.0)
    lever = camera_mount(0.6, 10.0, forward=0.5)
    assert pose_errors(T_est, T_true, planar=True, T_offset=lever)[0] == pytest.approx(
        2 * 0.5 * np.sin(np.deg2rad(5.0)), rel=1e-6)


def test_a_cold_kernel_cache_is_seen(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import numba

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    monkeypatch.setitem(os.environ, "NUMBA_CACHE_DIR", str(tmp_path))
    assert not kernels_compiled()
    (tmp_path / "mcl").mkdir()
    (tmp_path / "mcl" / "_kernels.predict-1.py311.nbi").write_bytes(b"")
    assert kernels_compiled()


MOUNT_WORDS = st.lists(st.sampled_from(
    ["0", "1", "-1", "0.5", "0.70710678", "1e300", "-1e-320", "nan", "inf", "1_0", "x", "#", ",", "0 0 0 1"]),
    max_size=18).map(" ".join)


@pytest.mark.filterwarnings("error")  # a numpy overflow warning is a line the user sees before the error
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(lines=st.lists(MOUNT_WORDS, min_size=1, max_size=5), raw=st.binary(max_size=16), inline=st.booleans())
@example(lines=["1e300 0 0 0 0 0 1"], raw=b"", inline=True)  # a rigid transform, far off the robot
@example(lines=["-1e-320 0 1 0 0 0.70710678 0.70710678"], raw=b"\n", inline=False)
@example(lines=["0 0 0 1e300 0 0 1"], raw=b"", inline=True)  # its norm overflowed: a warning line
@example(lines=["1e300 0 0 0", "0 1 0 0", "0 0 1 0", "0 0 0 1"], raw=b"", inline=False)
def test_fuzz_mount_and_pose_text_end_in_a_rigid_transform_or_a_config_error(
    tmp_path: Path, lines: list[str], raw: bytes, inline: bool
) -> None:
    """A mount or pose, inline or in a file, is a rigid finite transform or a ConfigError; a mount that
    reads as one is then on the robot or a DatasetError (rgbd_mcl.datasets.base.checked_mount)."""
    path = tmp_path / "mount.txt"
    path.write_bytes("\n".join(lines).encode() + raw)
    parsed = []
    for parse, source in ((frames.transform_from_text, lines[0] if inline else str(path)),
                          (frames.pose_from_text, lines[0])):
        with contextlib.suppress(ConfigError):
            parsed.append(parse(source))
    for T in parsed:
        R = T[:3, :3]
        assert T.shape == (4, 4) and np.isfinite(T).all() and np.array_equal(T[3], (0, 0, 0, 1))
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0
        with contextlib.suppress(DatasetError):
            assert np.array_equal(checked_mount(T), T)
