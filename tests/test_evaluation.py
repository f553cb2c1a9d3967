"""ATE, RPE, association and timing: known answers, and a cross-check against evo on the same files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rgbd_mcl.errors import ConfigError, DatasetError
from rgbd_mcl.evaluation import associate, ate, rpe, timing_stats, umeyama
from rgbd_mcl.geometry import matrix_from_xyz_rpy
from rgbd_mcl.trajectory import Trajectory, write_tum


def wobbly_path(n: int = 200, seed: int = 0) -> Trajectory:
    """A 3D path with smooth motion and real rotation, so alignment is well determined."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 4 * np.pi, n)
    xyz = np.stack([3 * np.cos(s), 2 * np.sin(1.3 * s), 0.3 * np.sin(0.7 * s)], axis=1)
    rpy = np.stack([0.1 * np.sin(s), 0.2 * np.cos(s), s], axis=1) + rng.normal(scale=1e-3, size=(n, 3))
    return Trajectory(100.0 + 0.05 * np.arange(n, dtype=np.float64), matrix_from_xyz_rpy(xyz, rpy))


def noisy(traj: Trajectory, sigma_t: float = 0.05, sigma_r: float = 0.02, seed: int = 1) -> Trajectory:
    rng = np.random.default_rng(seed)
    noise = matrix_from_xyz_rpy(rng.normal(scale=sigma_t, size=(len(traj), 3)),
                                rng.normal(scale=sigma_r, size=(len(traj), 3)))  # fmt: skip
    return Trajectory(traj.timestamps, traj.poses @ noise)


def rigid(x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> np.ndarray:
    return matrix_from_xyz_rpy(np.array([x, y, z]), np.array([roll, pitch, yaw]))


# ------------------------------------------------------------------------------------------ known answers


def test_identical_trajectories_have_zero_error() -> None:
    gt = wobbly_path()
    for align in (None, "se3", "sim3"):
        res = ate(gt, gt, align=align)
        assert res.rmse < 1e-9 and res.max < 1e-9 and res.rot_rmse_deg < 1e-6 and res.yaw_rmse_deg < 1e-6
        assert len(res.errors) == len(gt)
    r = rpe(gt, gt)
    assert r.trans_rmse < 1e-12 and r.rot_rmse_deg < 1e-6


def test_constant_offset_is_reported_without_alignment_and_removed_with_it() -> None:
    gt = wobbly_path()
    shifted = Trajectory(gt.timestamps, rigid(0.3, -0.4, 0.0, 0, 0, 0) @ gt.poses)
    res = ate(shifted, gt)
    np.testing.assert_allclose(res.errors, 0.5, atol=1e-12)
    assert res.rmse == pytest.approx(0.5) and res.median == pytest.approx(0.5)
    assert res.rot_rmse_deg < 1e-6
    assert ate(shifted, gt, align="se3").rmse < 1e-9
    # A world-frame translation does not change relative motion.
    assert rpe(shifted, gt).trans_rmse < 1e-9


def test_yaw_offset() -> None:
    gt = Trajectory.from_planar(np.arange(5.0), np.array([[i, 0.0, 0.1 * i] for i in range(5)]))
    est = Trajectory.from_planar(gt.timestamps, gt.to_planar() + [0.0, 0.0, np.radians(2.0)])
    res = ate(est, gt)
    np.testing.assert_allclose(res.yaw_errors_deg, 2.0, atol=1e-9)
    assert res.rot_rmse_deg == pytest.approx(2.0) and res.rmse < 1e-12


def test_rigid_transform_recovered_by_se3_and_scale_by_sim3() -> None:
    gt = wobbly_path()
    T = rigid(5.0, -2.0, 1.0, 0.3, -0.2, 2.0)
    est = Trajectory(gt.timestamps, np.linalg.inv(T) @ gt.poses)
    res = ate(est, gt, align="se3")
    assert res.rmse < 1e-9 and res.rot_rmse_deg < 1e-6 and res.scale == 1.0
    np.testing.assert_allclose(res.T_align, T, atol=1e-9)
    assert ate(est, gt).rmse > 1.0
    scaled = est.poses.copy()
    scaled[:, :3, 3] *= 0.5
    res = ate(Trajectory(gt.timestamps, scaled), gt, align="sim3")
    assert res.rmse < 1e-9 and res.scale == pytest.approx(2.0)


def test_umeyama_degenerate_points() -> None:
    line = np.stack([np.arange(5.0), np.zeros(5), np.zeros(5)], axis=1)
    with pytest.raises(DatasetError, match="spanning a plane"):
        umeyama(line, line)


def test_rpe_of_known_drift() -> None:
    # The estimate moves 1.1 m per step where the truth moves 1 m: 0.1 m relative error per pair.
    gt = Trajectory.from_planar(np.arange(10.0), np.array([[i, 0.0, 0.0] for i in range(10)]))
    est = Trajectory.from_planar(np.arange(10.0), np.array([[1.1 * i, 0.0, 0.0] for i in range(10)]))
    r = rpe(est, gt)
    np.testing.assert_allclose(r.trans_errors, 0.1, atol=1e-12)
    assert len(r.trans_errors) == 9
    r3 = rpe(est, gt, delta=3)
    np.testing.assert_allclose(r3.trans_errors, 0.3, atol=1e-12)
    assert r3.pairs.tolist() == [[0, 3], [3, 6], [6, 9]]
    assert len(rpe(est, gt, delta=3, all_pairs=True).trans_errors) == 7
    with pytest.raises(DatasetError, match="needs more than 10"):
        rpe(est, gt, delta=10)
    with pytest.raises(ConfigError, match="delta"):
        rpe(est, gt, delta=0)


# ------------------------------------------------------------------------------------------- association


def test_associate_one_to_one_nearest() -> None:
    a = np.array([0.0, 1.0, 2.0, 3.0])
    b = np.array([0.011, 0.99, 1.005, 2.5, 3.0])
    ia, ib = associate(a, b, max_dt=0.02)
    assert ia.tolist() == [0, 1, 3] and ib.tolist() == [0, 2, 4]
    # Greedy by difference: b=1.005 goes to a=1.0 (closer than to 1.01), so a=1.01 takes 0.99.
    ia, ib = associate(np.array([1.0, 1.01]), np.array([0.99, 1.005]), max_dt=0.025)
    assert ia.tolist() == [0, 1] and ib.tolist() == [1, 0]
    ia, ib = associate(a, b - 10.0, max_dt=0.02, offset=10.0)
    assert ia.tolist() == [0, 1, 3]
    assert associate(a, np.array([]), 0.1)[0].size == 0
    with pytest.raises(ConfigError):
        associate(a, b, max_dt=-1.0)


def test_ate_associates_by_timestamp() -> None:
    gt = wobbly_path()
    est = Trajectory(gt.timestamps[::3] + 0.004, gt.poses[::3])
    res = ate(est, gt)
    assert len(res.errors) == len(est) and res.rmse < 1e-12
    with pytest.raises(DatasetError, match="no estimate pose"):
        ate(Trajectory(est.timestamps + 1e4, est.poses), gt)
    with pytest.raises(DatasetError, match="paired by index"):
        ate(est, gt, max_dt=None)
    with pytest.raises(ConfigError, match="align"):
        ate(gt, gt, align="affine")  # type: ignore[arg-type]


def test_timing_stats() -> None:
    stats = timing_stats(list(range(1, 101)))
    assert stats.n == 100 and stats.median == 50.5 and stats.mean == 50.5 and stats.max == 100
    assert stats.p95 == pytest.approx(95.05)
    with pytest.raises(DatasetError):
        timing_stats([])


# ------------------------------------------------------------------------------------------- evo check


@pytest.fixture
def evo_pair(tmp_path: Path) -> tuple[Path, Path]:
    gt = wobbly_path(300)
    # A rigidly displaced, noisy estimate, with slightly shifted clocks and a few missing poses.
    est = noisy(Trajectory(gt.timestamps, rigid(0.4, -0.3, 0.1, 0.02, -0.03, 0.3) @ gt.poses))
    keep = np.ones(len(est), bool)
    keep[[5, 6, 100, 250]] = False
    est = Trajectory(est.timestamps[keep] + 0.003, est.poses[keep])
    write_tum(tmp_path / "gt.txt", gt)
    write_tum(tmp_path / "est.txt", est)
    return tmp_path / "est.txt", tmp_path / "gt.txt"


def _evo_metric(kind: str, relation: str, ref: object, est: object, **kwargs: object) -> float:
    from evo.core import metrics

    pose_relation = getattr(metrics.PoseRelation, relation)
    metric = metrics.APE(pose_relation) if kind == "ape" else metrics.RPE(pose_relation, **kwargs)
    metric.process_data((ref, est))
    return float(metric.get_statistic(metrics.StatisticsType.rmse))


@pytest.mark.parametrize("align", [None, "se3"])
def test_ate_matches_evo(evo_pair: tuple[Path, Path], align: str | None) -> None:
    pytest.importorskip("evo", reason="evo not installed (pip install 'rgbd-mcl[dev]') - no cross-check")
    from evo.core import sync
    from evo.tools import file_interface

    from rgbd_mcl.trajectory import read_tum

    est_path, gt_path = evo_pair
    ref = file_interface.read_tum_trajectory_file(str(gt_path))
    est = file_interface.read_tum_trajectory_file(str(est_path))
    ref, est = sync.associate_trajectories(ref, est, max_diff=0.01)
    if align == "se3":
        est.align(ref, correct_scale=False)
    ours = ate(read_tum(est_path), read_tum(gt_path), align=align, max_dt=0.01)  # type: ignore[arg-type]
    assert len(ours.errors) == ref.num_poses
    assert ours.rmse == pytest.approx(_evo_metric("ape", "translation_part", ref, est), abs=1e-6)
    assert ours.rot_rmse_deg == pytest.approx(_evo_metric("ape", "rotation_angle_deg", ref, est), abs=1e-6)
    assert ours.rmse > 0.01  # the check compares real errors, not zeros


@pytest.mark.parametrize(("delta", "all_pairs"), [(1, False), (5, False), (5, True)])
def test_rpe_matches_evo(evo_pair: tuple[Path, Path], delta: int, all_pairs: bool) -> None:
    pytest.importorskip("evo", reason="evo not installed (pip install 'rgbd-mcl[dev]') - no cross-check")
    from evo.core import metrics, sync
    from evo.tools import file_interface

    from rgbd_mcl.trajectory import read_tum

    est_path, gt_path = evo_pair
    ref = file_interface.read_tum_trajectory_file(str(gt_path))
    est = file_interface.read_tum_trajectory_file(str(est_path))
    ref, est = sync.associate_trajectories(ref, est, max_diff=0.01)
    kwargs = {"delta": delta, "delta_unit": metrics.Unit.frames, "all_pairs": all_pairs}
    ours = rpe(read_tum(est_path), read_tum(gt_path), delta=delta, all_pairs=all_pairs, max_dt=0.01)
    assert ours.trans_rmse == pytest.approx(
        _evo_metric("rpe", "translation_part", ref, est, **kwargs), abs=1e-6
    )
    assert ours.rot_rmse_deg == pytest.approx(
        _evo_metric("rpe", "rotation_angle_deg", ref, est, **kwargs), abs=1e-6
    )
    assert ours.trans_rmse > 0.01


# ------------------------------------------------------------------------ boundaries and every field


def test_association_bounds_and_refusals_word_for_word() -> None:
    # a difference of exactly max_dt pairs (0.5 and 0.25 are exact in binary); max_dt = 0 pairs equal stamps
    ia, ib = associate(np.array([0.0, 1.0]), np.array([0.5, 1.25]), max_dt=0.5)
    assert ia.tolist() == [0, 1] and ib.tolist() == [0, 1]
    assert associate(np.array([0.0, 1.0]), np.array([0.5, 1.25]), max_dt=0.25)[0].tolist() == [1]
    assert associate(np.array([2.0]), np.array([2.0]), max_dt=0.0)[1].tolist() == [0]
    none = associate(np.array([0.0]), np.array([5.0]), max_dt=0.1)
    assert none[0].dtype == np.int64 and none[1].dtype == np.int64 and none[0].size == 0
    with pytest.raises(ConfigError) as info:
        associate(np.array([0.0]), np.array([0.0]), max_dt=-1.0)
    assert str(info.value) == "max_dt: expected a time difference >= 0 seconds, got -1.0"
    for a, b in ((np.array([np.nan]), np.array([0.0])), (np.array([0.0]), np.array([np.inf]))):
        with pytest.raises(DatasetError) as info2:
            associate(a, b)
        assert str(info2.value) == "associate: expected finite timestamps, found NaN or inf"


def test_ate_pairing_messages_and_its_max_dt() -> None:
    gt = wobbly_path()
    est = Trajectory(gt.timestamps[::3] + 0.004, gt.poses[::3])
    with pytest.raises(DatasetError) as info:
        ate(est, gt, max_dt=None)
    assert str(info.value) == (f"estimate has {len(est)} poses, ground truth {len(gt)}; with max_dt=None they are "
                               "paired by index and must have equal length")
    with pytest.raises(DatasetError) as info:
        ate(est, gt, max_dt=0.003)  # the 4 ms offset is beyond it (the default 20 ms would pair them)
    assert str(info.value) == ("no estimate pose lies within max_dt=0.003 s of a ground-truth pose; check the clocks "
                               "(offset) or the time ranges")
    assert len(ate(est, gt, max_dt=0.005).errors) == len(est)


def test_ate_fields_for_errors_that_differ_per_pose() -> None:
    gt = Trajectory.from_planar(10.0 + np.arange(4.0), np.array([[i, 0.0, 0.0] for i in range(4)]))
    est = Trajectory.from_planar(gt.timestamps + 0.001, np.array([[i, d, np.radians(r)] for i, (d, r) in
                                                                  enumerate([(0.1, 1), (0.2, 2), (0.3, 3), (1.0, 8)])]))
    res = ate(est, gt)
    np.testing.assert_allclose(res.errors, [0.1, 0.2, 0.3, 1.0], atol=1e-12)
    assert res.mean == pytest.approx(0.4) and res.median == pytest.approx(0.25) and res.max == pytest.approx(1.0)
    assert res.rmse == pytest.approx(np.sqrt((0.01 + 0.04 + 0.09 + 1.0) / 4))
    np.testing.assert_allclose(res.rot_errors_deg, [1, 2, 3, 8], atol=1e-9)
    np.testing.assert_allclose(res.yaw_errors_deg, [1, 2, 3, 8], atol=1e-9)
    np.testing.assert_array_equal(res.timestamps, est.timestamps)
    np.testing.assert_array_equal(res.T_align, np.eye(4))


def test_umeyama_shapes_scale_default_planes_and_reflections() -> None:
    rng = np.random.default_rng(3)
    src = rng.normal(size=(20, 3))
    with pytest.raises(DatasetError) as info:
        umeyama(src, src[:5])
    assert str(info.value) == "umeyama: expected two (n, 3) point sets, got (20, 3) and (5, 3)"
    with pytest.raises(DatasetError, match=r"got \(20, 2\) and \(20, 2\)"):
        umeyama(src[:, :2], src[:, :2])
    R, t, s = umeyama(src, 2.0 * src)  # without scale by default
    assert s == 1.0
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
    # coplanar points determine the rotation; so do they at a micrometre scale
    T = rigid(1.0, 2.0, 3.0, 0.2, -0.1, 0.7)
    plane = np.column_stack([rng.normal(size=(20, 2)), np.zeros(20)])
    for scale in (1.0, 1e-7):
        R, t, s = umeyama(scale * plane, scale * plane @ T[:3, :3].T + scale * T[:3, 3])
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-9)
        np.testing.assert_allclose(t, scale * T[:3, 3], atol=1e-9 * max(scale, 1e-6))
    # points along a slanted line (singular values not exactly zero) are refused all the same
    line = np.outer(np.arange(6.0), [1.0, 1.0, 1.0]) / np.sqrt(3.0)
    with pytest.raises(DatasetError) as info:
        umeyama(line, line)
    assert str(info.value) == ("alignment needs matched positions spanning a plane; 6 poses along a line or a point "
                               "leave the rotation undetermined")
    # a mirror image fits a reflection best: the answer is still a proper rotation, the best one
    mirrored = src * [1.0, 1.0, -1.0]
    R, _, s = umeyama(src, mirrored, with_scale=True)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    d = np.linalg.svd((mirrored - mirrored.mean(0)).T @ (src - src.mean(0)) / 20, compute_uv=False)
    xs = src - src.mean(0)
    assert s == pytest.approx((d[0] + d[1] - d[2]) / (xs * xs).sum(axis=1).mean())


def test_rpe_fields_for_errors_that_differ_per_pair() -> None:
    gt = Trajectory.from_planar(np.arange(4.0), np.array([[i, 0.0, 0.0] for i in range(4)]))
    est = Trajectory.from_planar(np.arange(4.0), np.array([[0.0, 0, 0], [1.1, 0, np.radians(1)],
                                                           [2.3, 0, np.radians(4)], [3.3, 0, np.radians(4)]]))
    r = rpe(est, gt)
    assert r.pairs.dtype == np.int64 and r.pairs.tolist() == [[0, 1], [1, 2], [2, 3]]
    np.testing.assert_allclose(r.rot_errors_deg, [1.0, 3.0, 0.0], atol=1e-9)
    assert r.rot_mean_deg == pytest.approx(4.0 / 3) and r.rot_rmse_deg == pytest.approx(np.sqrt(10.0 / 3))
    assert r.trans_max == pytest.approx(r.trans_errors.max()) and r.trans_max > r.trans_median > 0
    assert r.trans_mean == pytest.approx(r.trans_errors.mean()) and r.trans_median == pytest.approx(
        np.median(r.trans_errors))
    assert len(set(np.round(r.trans_errors, 9))) == 3  # three different errors: the fields are not one value


def test_timing_stats_refusals_word_for_word() -> None:
    with pytest.raises(DatasetError) as info:
        timing_stats([])
    assert str(info.value) == "timing_stats: expected at least one sample, got none"
    with pytest.raises(DatasetError) as info:
        timing_stats([1.0, float("nan")])
    assert str(info.value) == "timing_stats: expected finite samples, found NaN or inf"


def test_yaw_error_signs_large_angles_and_half_turn_flips() -> None:
    """Yaw errors keep their sign and stay right beyond 90 deg; a half turn about a level axis (a flip, all
    tilt) has no yaw, a half turn about z is 180 deg (wrapped to -180)."""
    from rgbd_mcl.evaluation import yaw_errors_deg

    def rz(deg: float) -> np.ndarray:
        return rigid(0, 0, 0, 0, 0, np.radians(deg))[:3, :3]

    for deg in (-30.0, 30.0, 120.0, -150.0, 179.0):
        assert yaw_errors_deg(rz(deg), np.eye(3)) == pytest.approx(deg, abs=1e-9)
        assert yaw_errors_deg(rz(deg + 10.0), rz(10.0)) == pytest.approx(deg, abs=1e-9)
    np.testing.assert_allclose(yaw_errors_deg(np.stack([rz(-30.0), rz(120.0)]), np.stack([np.eye(3)] * 2)),
                               [-30.0, 120.0], atol=1e-9)
    for flip in (np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0])):
        assert yaw_errors_deg(flip, np.eye(3)) == pytest.approx(0.0, abs=1e-9)
    assert yaw_errors_deg(np.diag([-1.0, -1.0, 1.0]), np.eye(3)) == pytest.approx(-180.0, abs=1e-9)
