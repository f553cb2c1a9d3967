"""The filter's state in every run: ESS, covariance and particle count per iteration, snapshots,
consistency of the reported covariance."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rgbd_mcl.camera import RGBDFrame
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.geometry import matrix_from_planar
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.estimation import effective_sample_size
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.localizer import Localizer, PoseEstimate
from rgbd_mcl.mcl.motion import MotionNoise
from rgbd_mcl.pipeline.consistency import consistency
from rgbd_mcl.pipeline.results import RunWriter, new_run_folder
from rgbd_mcl.pipeline.run import Record, run
from rgbd_mcl.pipeline.snapshots import (
    CONVERGED_HOLD,
    ParticleSnapshots,
    converged_iteration,
    pose_rows,
    read_snapshots,
)
from tests.builders import T_BC, K, render, route

CONFIG = FilterConfig(particles=60, points=120, seed=2, motion=MotionNoise(trans_per_m=0.2, rot_per_m=0.1))


def steps_of(poses: np.ndarray) -> list[Step]:
    out = []
    for i, T in enumerate(poses):
        depth, rgb = render(T @ T_BC)
        out.append(Step(0.1 * i, T, RGBDFrame(0.1 * i, depth, rgb), T))
    return out


def test_effective_sample_size_spans_one_to_n() -> None:
    assert effective_sample_size(np.zeros(50)) == pytest.approx(50.0)
    assert effective_sample_size(np.r_[0.0, np.full(9, -800.0)]) == pytest.approx(1.0)
    assert effective_sample_size(np.log([0.5, 0.5, 1e-300, 1e-300])) == pytest.approx(2.0)


def test_ess_is_of_the_weights_before_resampling(room_map: ColorPointMap) -> None:
    poses = route(3)
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(poses[0])
    for step in steps_of(poses):
        pose = loc.update(step.timestamp, step.T_odom_base, step.sensor.depth, step.sensor.rgb)
        states, w = loc.filter.weighted_particles()
        assert w.sum() == pytest.approx(1.0) and w.std() > 0  # the weighted set, not the resampled one
        assert pose.ess == pytest.approx(1.0 / np.sum(w**2)) and 1.0 <= pose.ess < CONFIG.particles
        assert not np.shares_memory(states, loc.filter.states)  # resampling made the next set


def fake_records(errors: np.ndarray, cov: np.ndarray) -> tuple[list[Record], np.ndarray]:
    """Records at the origin with covariance ``cov`` (3x3 over x, y, yaw) and truth offset by ``errors``."""
    full = np.zeros((6, 6))
    full[np.ix_([0, 1, 5], [0, 1, 5])] = cov
    T = np.eye(4)
    est = PoseEstimate(0.0, T, full, 10, 10, 0, 1.0, np.zeros(3), {}, 10.0)
    records = [Record(i, 0.1 * i, T, est, {}, 10, 0.0, 0.0) for i in range(len(errors))]
    truth = matrix_from_planar(-errors[:, 0], -errors[:, 1], -errors[:, 2])
    return records, truth


def test_consistency_of_an_honest_and_of_a_too_wide_covariance() -> None:
    rng = np.random.default_rng(0)
    cov = np.diag([0.02**2, 0.01**2, 0.03**2])
    cov[0, 1] = cov[1, 0] = 0.5 * 0.02 * 0.01
    errors = rng.multivariate_normal(np.zeros(3), cov, size=4000)
    records, truth = fake_records(errors, cov)
    honest = consistency(records, truth, planar=True)
    assert honest["covariance_2sigma_fraction"] == pytest.approx(1 - np.exp(-2), abs=0.02)
    assert honest["covariance_2sigma_expected"] == pytest.approx(1 - np.exp(-2))
    assert honest["nees_mean"] == pytest.approx(3.0, rel=0.06) and honest["nees_dof"] == 3
    wide = consistency(*fake_records(errors, 4 * cov), planar=True)  # sigma twice too large
    assert wide["covariance_2sigma_fraction"] > 0.99 and wide["nees_mean"] == pytest.approx(0.75, rel=0.06)
    assert consistency(records, np.full_like(truth, np.nan), planar=True) == {}


def test_every_iteration_writes_covariance_ess_and_particles(tmp_path, room_map: ColorPointMap) -> None:
    poses = route(4)
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(poses[0])
    run_dir = new_run_folder(tmp_path)
    with RunWriter(run_dir) as writer:
        records = run(loc, steps_of(poses), writer.write)
    lines = [json.loads(x) for x in (run_dir / "iterations.jsonl").read_text().splitlines()]
    for line, record in zip(lines, records, strict=True):
        np.testing.assert_allclose(line["covariance"], record.estimate.covariance)
        assert np.array(line["covariance"]).shape == (6, 6) and line["covariance"][0][0] > 0
        assert line["ess"] == pytest.approx(record.estimate.ess) and line["particles"] == CONFIG.particles


def test_snapshots_keep_first_every_converged_and_last(tmp_path, room_map: ColorPointMap) -> None:
    poses = route(8)
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(poses[0])
    expected: dict[int, np.ndarray] = {}
    snaps = ParticleSnapshots(tmp_path / "particles.npz", every=3)

    def keep(localizer: Localizer, record: Record, step: Step) -> None:
        expected[record.iteration] = pose_rows(localizer.filter.weighted_particles()[0])

    with snaps:
        run(loc, steps_of(poses), observers=[keep, snaps])
        assert [s.iteration for s in read_snapshots(tmp_path / "particles.npz")] == [0, 3, 4, 6]  # on disk already
    got = read_snapshots(tmp_path / "particles.npz")
    assert [(s.iteration, s.reason) for s in got] == [(0, "first"), (3, "every"), (4, "converged"), (6, "every"),
                                                      (7, "last")]
    for s in got:
        np.testing.assert_allclose(s.poses, expected[s.iteration], atol=1e-5)
        # the weighted set: twice the count on a frame whose motion noise was widened (mcl.adaptation)
        assert s.poses.shape[0] in (CONFIG.particles, 2 * CONFIG.particles) and s.poses.shape[1] == 6
        assert s.weights.sum() == pytest.approx(1.0, abs=1e-5)
    with np.load(tmp_path / "particles.npz", allow_pickle=False) as data:  # plain arrays, no pickle
        assert set(data.files) == {"iteration", "timestamp", "reason", "offsets", "poses", "weights"}


def test_an_interrupted_run_keeps_its_snapshots_and_its_last_set(tmp_path, room_map: ColorPointMap) -> None:
    poses = route(6)
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(poses[0])

    def stop(localizer: Localizer, record: Record, step: Step) -> None:
        if record.iteration == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt), ParticleSnapshots(tmp_path / "p.npz", every=100) as snaps:
        run(loc, steps_of(poses), observers=[snaps, stop])
    saved = [(s.iteration, s.reason) for s in read_snapshots(tmp_path / "p.npz")]
    assert [i for i, _ in saved] == [0, 4] and saved[0][1] == "first"
    assert saved[1][1].split("+")[-1] == "last"  # the set at the interruption, whatever else it was


def test_convergence_needs_a_steady_dominant_cluster() -> None:
    def records(xs, weights):
        out = []
        for i, (x, w) in enumerate(zip(xs, weights, strict=True)):
            T = matrix_from_planar(x, 0.0, 0.0)
            est = PoseEstimate(0.1 * i, T, np.eye(6), 10, 10, i, w, np.zeros(3), {}, 10.0)
            out.append(Record(i, 0.1 * i, T, est, {}, 10, 0.0, 0.0))
        return out

    steady = [0.0] * 8
    assert converged_iteration(records(steady, [1.0] * 8)) == CONVERGED_HOLD - 1
    # a confident jump across the map restarts the count; a weak cluster does too
    assert converged_iteration(records([0, 0, 0, 3, 3, 3, 3, 3, 3], [1.0] * 9)) == 3 + CONVERGED_HOLD
    # moving as odometry says is steady
    moving = records([0.2 * i for i in range(6)], [1.0] * 6)
    assert converged_iteration(moving, np.stack([r.T_map_base for r in moving])) == CONVERGED_HOLD - 1
    assert converged_iteration(moving) is None  # without odometry the estimate should stand still
    assert converged_iteration(records(steady, [1, 1, 0.5, 1, 1, 1, 1, 1])) == 3 + CONVERGED_HOLD - 1
    assert converged_iteration(records(steady[:4], [1.0] * 4)) is None


def test_consistency_of_a_tilted_6dof_estimate_is_in_its_own_tangent() -> None:
    """A camera looking along the world's x (its z forward, y down) with errors drawn from the 6-DOF
    covariance the filter reports (position in the map frame, rotation vector in the estimate's frame):
    the NEES averages 6. Euler-angle differences in the map frame mix a tilted frame's axes and do not."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(1)
    cov = np.diag([0.02, 0.01, 0.015, 0.004, 0.03, 0.01]) ** 2
    cov[3, 4] = cov[4, 3] = 0.5 * 0.004 * 0.03
    T_est = np.eye(4)
    T_est[:3, :3] = Rotation.from_euler("xyz", [-90, 0, -90], degrees=True).as_matrix() @ Rotation.from_euler(
        "x", 20, degrees=True).as_matrix()  # optical frame pitched down
    errors = rng.multivariate_normal(np.zeros(6), cov, size=10000)
    truth = np.repeat(T_est[None], len(errors), axis=0)
    truth[:, :3, 3] -= errors[:, :3]
    truth[:, :3, :3] = T_est[:3, :3] @ Rotation.from_rotvec(-errors[:, 3:]).as_matrix()
    est = PoseEstimate(0.0, T_est, cov, 10, 10, 0, 1.0, np.zeros(7), {}, 10.0)
    records = [Record(i, 0.1 * i, T_est, est, {}, 10, 0.0, 0.0) for i in range(len(errors))]
    c = consistency(records, truth, planar=False)
    assert c["nees_mean"] == pytest.approx(6.0, rel=0.06) and c["nees_dof"] == 6
    assert c["covariance_2sigma_fraction"] == pytest.approx(c["covariance_2sigma_expected"], abs=0.02)
    # the score of the truth under its own Gaussian: -(6 + log det(2 pi cov)) / 2 on average
    expected = -0.5 * (6.0 + np.linalg.slogdet(2 * np.pi * cov)[1])
    assert c["log_score_mean"] == pytest.approx(expected, abs=0.1)


def _snapshot_arrays() -> dict[str, np.ndarray]:
    """Two snapshots of 3 and 2 particles, as ParticleSnapshots writes them."""
    return {"iteration": np.array([0, 5]), "timestamp": np.array([0.0, 0.5]), "reason": np.array(["first", "last"]),
            "offsets": np.array([0, 3, 5]), "poses": np.zeros((5, 6), np.float32),
            "weights": np.full(5, 0.2, np.float32)}


@pytest.mark.parametrize(("change", "named"), [
    ({"offsets": np.array([0, 10**12, 2 * 10**12])}, "offsets"),  # ended in a ValueError of numpy's own
    ({"offsets": np.array([0, -3, 5])}, "offsets"),  # these four were plotted as if nothing were wrong
    ({"weights": np.ones(3, np.float32)}, "weights"),
    ({"poses": np.zeros((5, 7), np.float32)}, "poses"),
    ({"reason": np.array(["first"])}, "reason"),
    ({"iteration": np.array(["a", "b"])}, "iteration"),
    ({"iteration": np.array(5)}, "iteration"),  # a scalar: len() of it was a TypeError
    ({"poses": None}, "poses"),
])
def test_a_damaged_snapshot_file_is_refused_by_array(tmp_path: Path, change: dict, named: str) -> None:
    arrays = {k: v for k, v in {**_snapshot_arrays(), **change}.items() if v is not None}
    np.savez(tmp_path / "particles.npz", **arrays)
    with pytest.raises(ValueError, match=f"'{named}'"):
        read_snapshots(tmp_path / "particles.npz")
    np.savez(tmp_path / "good.npz", **_snapshot_arrays())
    assert [len(s.weights) for s in read_snapshots(tmp_path / "good.npz")] == [3, 2]


def test_a_snapshot_bomb_is_refused_before_it_inflates(tmp_path: Path) -> None:
    # 0.5 MB on disk inflating to 480 MB of poses (the probe's 2 MB, to 2.4 GB: the plot reached 23 GB)
    import io
    import zipfile

    arrays = _snapshot_arrays()
    np.savez(tmp_path / "particles.npz", **{k: v for k, v in arrays.items() if k != "poses"})
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f4", "fortran_order": False, "shape": (2 * 10**7, 6)})
    with zipfile.ZipFile(tmp_path / "particles.npz", "a", zipfile.ZIP_DEFLATED) as zf, \
            zf.open("poses.npy", "w", force_zip64=True) as member:
        member.write(header.getvalue())
        for _ in range(24 * 2 * 10**7 // (1 << 24) + 1):
            member.write(bytes(1 << 24))
    assert (tmp_path / "particles.npz").stat().st_size < 1 << 20
    with pytest.raises(ValueError, match="'poses' inflates"):
        read_snapshots(tmp_path / "particles.npz")


def test_six_dof_snapshot_rows_are_roll_pitch_yaw_as_documented() -> None:
    # the 6-DOF state holds a quaternion: its rows were written as they were, 7 columns under a 6-column
    # layout, and the file's own reader now refuses that
    from rgbd_mcl.geometry import matrix_from_xyz_rpy
    from rgbd_mcl.mcl.state import state_from_matrix
    from rgbd_mcl.pipeline.snapshots import pose_rows

    xyz, rpy = np.array([1.0, -2.0, 0.5]), np.array([0.1, -0.2, 2.5])
    states = np.stack([state_from_matrix(matrix_from_xyz_rpy(xyz, rpy), 6)] * 2, axis=1)
    np.testing.assert_allclose(pose_rows(states), np.tile(np.r_[xyz, rpy], (2, 1)), atol=1e-12)
