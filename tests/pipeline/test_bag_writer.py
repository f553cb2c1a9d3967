"""``localize --out-bag``: the run as a ROS 2 bag that rosbags (and so Foxglove, ros2 bag play) reads
back: every frame's /amcl_pose equals trajectory.txt, map -> odom composes with odometry to it."""

from __future__ import annotations

import numpy as np
import pytest

from rgbd_mcl.cli import main
from rgbd_mcl.geometry import matrix_from_xyz_quat
from rgbd_mcl.trajectory import read_tum
from tests.cli.test_localize_cli import N, files  # noqa: F401  (files is a fixture)

rosbags = pytest.importorskip("rosbags")


def _matrix(p, q) -> np.ndarray:
    return np.asarray(matrix_from_xyz_quat(np.array([p.x, p.y, p.z]), np.array([q.x, q.y, q.z, q.w])))


def test_the_bag_holds_the_estimates_the_run_wrote(files, tmp_path, capsys) -> None:  # noqa: F811
    from rosbags.highlevel import AnyReader

    seq = files["seq"]
    bag = tmp_path / "run_bag"
    code = main(["localize", str(seq), "--map", str(files["map"]), "--odometry", str(seq / "groundtruth.txt"),
                 "--depth-scale", "1000", "--state", "6dof", "--particles", "60", "--points", "100", "--out", str(tmp_path / "runs"),
                 "--out-bag", str(bag), "-q"])
    assert code == 0, capsys.readouterr().err
    run = (tmp_path / "runs" / "latest").resolve()
    estimate, odometry = read_tum(run / "trajectory.txt"), read_tum(run / "odometry.txt")
    with AnyReader([bag]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {"/amcl_pose": N, "/particle_cloud": N, "/tf": N}
        by_topic: dict[str, list] = {}
        for conn, stamp, raw in reader.messages():
            by_topic.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw, conn.msgtype)))
    poses = [msg for _, msg in sorted(by_topic["/amcl_pose"], key=lambda e: e[0])]
    got = np.stack([_matrix(p.pose.pose.position, p.pose.pose.orientation) for p in poses])
    np.testing.assert_allclose(got, estimate.poses, atol=1e-6)
    assert np.asarray(poses[-1].pose.covariance).reshape(6, 6)[0, 0] > 0
    tfs = [msg.transforms[0] for _, msg in sorted(by_topic["/tf"], key=lambda e: e[0])]
    assert all(tf.header.frame_id == "map" and tf.child_frame_id == "odom" for tf in tfs)
    for tf, T_odom, T in zip(tfs, odometry.poses, estimate.poses, strict=True):
        np.testing.assert_allclose(_matrix(tf.transform.translation, tf.transform.rotation) @ T_odom, T, atol=1e-6)
    clouds = [msg for _, msg in by_topic["/particle_cloud"]]
    assert len(clouds[0].poses) == 60
    # an existing folder is never overwritten, and the refusal comes before a run folder is made
    runs = sorted((tmp_path / "runs").glob("2*"))
    assert main(["localize", str(seq), "--map", str(files["map"]), "--odometry", str(seq / "groundtruth.txt"),
                 "--depth-scale", "1000", "--state", "6dof", "--out", str(tmp_path / "runs"), "--out-bag", str(bag), "-q"]) == 2
    assert f"--out-bag {bag}: exists" in capsys.readouterr().err
    assert sorted((tmp_path / "runs").glob("2*")) == runs
