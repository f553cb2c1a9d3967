"""Trajectory value type, TUM reading/writing, the incremental writer and fuzzing of the reader."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rgbd_mcl.errors import DatasetError
from rgbd_mcl.geometry import matrix_from_xyz_rpy
from rgbd_mcl.trajectory import Trajectory, TumWriter, read_tum, write_tum


def random_trajectory(n: int = 50, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    t = 1305031102.175304 + np.cumsum(rng.uniform(0.01, 0.1, n))
    T = matrix_from_xyz_rpy(rng.normal(size=(n, 3)), rng.uniform(-3, 3, size=(n, 3)))
    return Trajectory(t, T)


def test_round_trip_is_exact(tmp_path: Path) -> None:
    traj = random_trajectory()
    write_tum(tmp_path / "t.txt", traj)
    back = read_tum(tmp_path / "t.txt")
    np.testing.assert_array_equal(back.timestamps, traj.timestamps)
    xyz, q = traj.to_xyz_quat()
    xyz2, q2 = back.to_xyz_quat()
    np.testing.assert_array_equal(xyz2, xyz)
    np.testing.assert_allclose(q2, q, atol=1e-15)
    np.testing.assert_allclose(back.poses, traj.poses, atol=1e-14)


def test_tum_lines_comments_and_normalisation(tmp_path: Path) -> None:
    path = tmp_path / "gt.txt"
    path.write_text(
        "# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n\n"
        "1305031102.1753 1.3405 0.6266 1.6575 0.6574 0.6126 -0.2949 -0.3248\n"
        "1305031102.1853\t1.3 0.6 1.6   0 0 0 1.0001\n"
    )
    traj = read_tum(path)
    assert len(traj) == 2
    assert traj.timestamps[0] == 1305031102.1753
    np.testing.assert_allclose(traj.poses[1, :3, :3], np.eye(3), atol=1e-12)
    _, q = traj.to_xyz_quat()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0)
    # a byte-order mark, as Windows editors save UTF-8: before, its first line was no comment but 9 columns
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    np.testing.assert_array_equal(read_tum(path).poses, traj.poses)


def test_planar_helpers() -> None:
    xy_yaw = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, np.pi / 2], [-1.0, 0.5, -3.0]])
    traj = Trajectory.from_planar([0.0, 1.0, 2.0], xy_yaw)
    np.testing.assert_allclose(traj.to_planar(), xy_yaw, atol=1e-12)
    np.testing.assert_allclose(traj.positions[:, :2], xy_yaw[:, :2])
    assert traj.subset(np.array([0, 2])).timestamps.tolist() == [0.0, 2.0]


def test_value_type_validation() -> None:
    with pytest.raises(DatasetError, match="strictly increasing"):
        Trajectory(np.array([0.0, 0.0]), np.tile(np.eye(4), (2, 1, 1)))
    with pytest.raises(DatasetError, match=r"shape \(2, 4, 4\)"):
        Trajectory(np.array([0.0, 1.0]), np.eye(4))
    with pytest.raises(DatasetError, match="rigid"):
        Trajectory(np.array([0.0]), 2 * np.eye(4)[None])
    poses = np.tile(np.eye(4), (1, 1, 1))
    traj = Trajectory(np.array([0.0]), poses)
    poses[0, 0, 3] = 5.0  # the value holds its own copy
    assert traj.poses[0, 0, 3] == 0.0
    assert not traj.poses.flags.writeable


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("1.0 2 3 4 0 0 0", "7 columns; expected 8"),
        ("1.0 2 3 4 0 0 0 1 9", "9 columns; expected 8"),
        ("1.0 2 3 x 0 0 0 1", "non-numeric"),
        ("1.0 2 3 nan 0 0 0 1", "NaN or inf"),
        ("2.0 1e300 3 4 0 0 0 1", "a position 1e\\+300 m from the origin; expected at most 1e\\+08 m"),
        ("2.0 2 -2e8 4 0 0 0 1", "a position 2e\\+08 m"),
        ("1.0 2 3 4 0 0 0 0", "zero quaternion"),
        ("1.0 2 3 4 0 0 0 2", "quaternion norm 2"),
        ("0.5 2 3 4 0 0 0 1", "not after the previous 1.0"),
    ],
)
def test_errors_name_file_and_line(tmp_path: Path, line: str, message: str) -> None:
    """A position of 1e300 m (one corrupt odometry step) ran to 'ATE RMSE inf cm' before it was refused."""
    path = tmp_path / "bad.txt"
    path.write_text("# header\n1.0 0 0 0 0 0 0 1\n" + line + "\n")
    with pytest.raises(DatasetError, match=f"bad.txt:3: .*{message}"):
        read_tum(path)


def test_missing_and_binary_files(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such trajectory file"):
        read_tum(tmp_path / "absent.txt")
    (tmp_path / "bin.txt").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(DatasetError, match="not UTF-8"):
        read_tum(tmp_path / "bin.txt")
    (tmp_path / "empty.txt").write_text("# nothing yet\n")
    assert len(read_tum(tmp_path / "empty.txt")) == 0


def test_writer_flushes_each_line(tmp_path: Path) -> None:
    path = tmp_path / "live.txt"
    traj = random_trajectory(5)
    with TumWriter(path) as out:
        for t, T in zip(traj.timestamps, traj.poses, strict=True):
            out.write(t, T)
            # Readable while still open: every pose so far is on disk.
            assert len(read_tum(path)) == out.count
        out.write_planar(traj.timestamps[-1] + 1.0, 1.0, 2.0, 0.5)
        with pytest.raises(DatasetError, match="not after the previous"):
            out.write(traj.timestamps[0], traj.poses[0])
        with pytest.raises(DatasetError, match=r"\(4, 4\)"):
            out.write(1e12, np.eye(3))
    back = read_tum(path)
    assert len(back) == 6
    np.testing.assert_allclose(back.to_planar()[-1], [1.0, 2.0, 0.5], atol=1e-12)
    with pytest.raises(DatasetError, match="closed"):
        out.write(1e12, np.eye(4))


def test_killed_writer_leaves_valid_file(tmp_path: Path) -> None:
    path = tmp_path / "killed.txt"
    script = (
        "import os, numpy as np\n"
        "from rgbd_mcl.trajectory import TumWriter\n"
        f"w = TumWriter({str(path)!r})\n"
        "for i in range(3):\n"
        "    w.write(float(i), np.eye(4))\n"
        "os._exit(1)  # no close, no interpreter clean-up: like a crash\n"
    )
    subprocess.run([sys.executable, "-c", script], check=False, timeout=60)
    assert read_tum(path).timestamps.tolist() == [0.0, 1.0, 2.0]


def test_write_error_is_dataset_error(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="cannot"):
        TumWriter(tmp_path / "no" / "such" / "dir.txt")
    (tmp_path / "afile").write_text("x\n")
    with pytest.raises(DatasetError, match="cannot write"):
        write_tum(tmp_path / "afile" / "dir.txt", random_trajectory(2))  # a file where a folder must be
    write_tum(tmp_path / "new" / "dir.txt", random_trajectory(2))  # a missing folder is made


LINE = st.lists(
    st.one_of(
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.sampled_from(["0", "1", "-0.5", "#", "1e400", "nan", "abc", "", "0x10", "1_0"]),
        st.text(max_size=4),
    ),
    max_size=10,
).map(" ".join)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(lines=st.lists(LINE, max_size=8), raw=st.binary(max_size=64))
def test_fuzz_read_tum_raises_only_dataset_error(tmp_path: Path, lines: list[str], raw: bytes) -> None:
    path = tmp_path / "fuzz.txt"
    path.write_bytes("\n".join(lines).encode("utf-8", "surrogatepass") + raw)
    try:
        traj = read_tum(path)
    except DatasetError:
        return
    assert np.isfinite(traj.poses).all()


# ----------------------------------------------------------------- refusals word for word, and read-only


def refusal(call, *args, **kwargs) -> str:
    with pytest.raises(DatasetError) as info:
        call(*args, **kwargs)
    return str(info.value)


def test_trajectory_refusals_word_for_word() -> None:
    eye = np.tile(np.eye(4), (3, 1, 1))
    assert refusal(Trajectory, np.zeros((3, 1)), eye) == "trajectory timestamps: expected shape (n,), got (3, 1)"
    bad = eye.copy()
    bad[1, 0, 3] = np.nan  # finite timestamps, one pose not
    assert refusal(Trajectory, np.arange(3.0), bad) == (
        "trajectory: expected finite timestamps and poses, found NaN or inf")
    assert refusal(Trajectory, np.array([0.0, np.inf, 2.0]), eye) == (
        "trajectory: expected finite timestamps and poses, found NaN or inf")
    assert refusal(Trajectory, np.array([0.0, 1.0, 1.0, 2.0]), np.tile(np.eye(4), (4, 1, 1))) == (
        "trajectory timestamps: expected strictly increasing, t[2] <= t[1]")
    assert refusal(Trajectory, np.array([0.0, 1.0, 0.5]), eye) == (
        "trajectory timestamps: expected strictly increasing, t[2] <= t[1]")
    for row in ([0.0, 0.0, 0.0, 2.0], [0.0, 0.5, 0.0, 1.0]):  # an orthonormal R under a wrong last row
        wrong = eye.copy()
        wrong[2, 3] = row
        assert refusal(Trajectory, np.arange(3.0), wrong) == (
            "trajectory poses: expected rigid transforms (orthonormal R, last row 0 0 0 1), R^T R deviates from I by 0")


def test_trajectory_arrays_are_float_and_read_only() -> None:
    traj = Trajectory([0, 1], np.tile(np.eye(4, dtype=int), (2, 1, 1)))  # type: ignore[arg-type]
    assert traj.timestamps.dtype == np.float64 and traj.poses.dtype == np.float64
    with pytest.raises(ValueError, match="read-only"):
        traj.timestamps[0] = 5.0
    with pytest.raises(ValueError, match="read-only"):
        traj.poses[0, 0, 3] = 5.0


def test_read_tum_refusals_and_normalisation(tmp_path: Path) -> None:
    path = tmp_path / "t.txt"
    path.write_text("1.0 0 0 0 0 0 0 1\n# c\n1.0 0 0 0 0 0 0 1\n")
    assert refusal(read_tum, path) == (
        f"{path}:3: timestamp 1.0 is not after the previous 1.0; expected strictly increasing timestamps")
    path.write_text("1.0 0 0 0 0 0 0 1.0000005\n")  # within the tolerance: normalised, not refused
    q = read_tum(path).to_xyz_quat()[1]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=1e-15)
    assert refusal(read_tum, tmp_path) == f"{tmp_path}: expected a trajectory file, found a directory"


def test_writer_fsyncs_each_line_only_when_asked(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from rgbd_mcl import trajectory

    synced: list[int] = []
    monkeypatch.setattr(trajectory.os, "fsync", lambda fd: synced.append(fd))
    with TumWriter(tmp_path / "a.txt") as out:
        out.write(1.0, np.eye(4))
    assert synced == []
    with TumWriter(tmp_path / "b.txt", fsync=True) as out:
        out.write(1.0, np.eye(4))
        out.write(2.0, np.eye(4))
        assert len(synced) == 3 and all(isinstance(fd, int) for fd in synced)  # the header and two poses
        assert refusal(out.write, 2.0, np.eye(4)) == (
            f"{tmp_path / 'b.txt'}: timestamp 2.0 is not after the previous 2.0; expected strictly increasing "
            "finite timestamps")


def test_a_scaled_rotation_is_not_rigid_and_xyz_comes_back_as_rows() -> None:
    scaled = np.tile(np.eye(4), (2, 1, 1))
    scaled[1, :3, :3] *= 1.1  # R^T R = 1.21 I
    assert refusal(Trajectory, np.arange(2.0), scaled) == (
        "trajectory poses: expected rigid transforms (orthonormal R, last row 0 0 0 1), R^T R deviates from I by 0.21")
    xyz, q = random_trajectory(5).to_xyz_quat()
    assert xyz.shape == (5, 3) and q.shape == (5, 4)


def test_text_inputs_are_bounded_by_the_memory_budget(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from rgbd_mcl import trajectory

    path = tmp_path / "t.txt"
    write_tum(path, random_trajectory(5))
    size = path.stat().st_size
    monkeypatch.setattr(trajectory, "memory_budget", lambda: size)
    assert len(read_tum(path)) == 5
    monkeypatch.setattr(trajectory, "memory_budget", lambda: size - 1)
    got = refusal(read_tum, path)
    assert got.startswith(f"{path}: trajectory file: ") and str(size - 1) in got.replace(",", ""), got


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation of ``angle`` about the unit ``axis``, written out (no library's slerp to agree with)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_poses_at_interpolates_on_the_shortest_arc_and_keeps_samples_bit_for_bit() -> None:
    from rgbd_mcl.trajectory import poses_at

    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    T0, T1 = np.eye(4), np.eye(4)
    T1[:3, :3], T1[:3, 3] = _rodrigues(axis, 1.2), (0.4, -0.2, 0.1)
    T0[:3, 3] = (0.0, 0.0, 1.0)
    times, poses = np.array([5.0, 5.1]), np.stack([T0, T1])
    out = poses_at(times, poses, np.array([5.025, 5.0, 5.1]))
    np.testing.assert_allclose(out[0, :3, :3], _rodrigues(axis, 0.3), atol=1e-12)  # a quarter of the arc
    np.testing.assert_allclose(out[0, :3, 3], 0.75 * T0[:3, 3] + 0.25 * T1[:3, 3], atol=1e-12)
    assert (out[1] == T0).all() and (out[2] == T1).all()


def test_poses_at_takes_the_ends_within_the_tolerance_and_leaves_gaps_empty() -> None:
    from rgbd_mcl.trajectory import POSE_MAX_GAP_S, POSE_TOLERANCE_S, poses_at

    times = np.array([0.0, 0.1, 0.1 + POSE_MAX_GAP_S + 0.1])
    poses = matrix_from_xyz_rpy(np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]), np.zeros((3, 3)))
    stamps = np.array([-0.9 * POSE_TOLERANCE_S, -1.1 * POSE_TOLERANCE_S, 0.05, 0.3,
                       times[-1] + 0.9 * POSE_TOLERANCE_S, times[-1] + 1.1 * POSE_TOLERANCE_S])
    out = poses_at(times, poses, stamps)
    assert (out[0] == poses[0]).all() and (out[4] == poses[2]).all()
    np.testing.assert_allclose(out[2, 0, 3], 0.5)
    assert np.isnan(out[[1, 3, 5]]).all()  # before, in the gap, after
    assert np.isnan(poses_at(np.zeros(0), np.zeros((0, 4, 4)), np.array([0.0]))).all()
