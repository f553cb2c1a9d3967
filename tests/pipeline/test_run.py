"""The one loop (pipeline.run), its summaries and the results folder it writes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rgbd_mcl.camera import RGBDFrame
from rgbd_mcl.datasets.base import Step
from rgbd_mcl.geometry import matrix_from_planar
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.filter import PHASES, FilterConfig
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.mcl.motion import MotionNoise
from rgbd_mcl.pipeline.results import RunWriter, new_run_folder, write_json
from rgbd_mcl.pipeline.run import pose_errors, run, timing_summary
from rgbd_mcl.pipeline.summary import odometry_ate, run_summary
from rgbd_mcl.trajectory import read_tum
from tests.builders import T_BC, K, render, route

CONFIG = FilterConfig(particles=100, points=150, seed=1, motion=MotionNoise(trans_per_m=0.2, rot_per_m=0.1))


def frame_steps(poses: np.ndarray, odom: np.ndarray) -> list[Step]:
    steps = []
    for i, T in enumerate(poses):
        depth, rgb = render(T @ T_BC)
        steps.append(Step(0.1 * i, odom[i], RGBDFrame(0.1 * i, depth, rgb), T))
    return steps


def test_pose_errors_in_the_plane_and_in_space() -> None:
    a = matrix_from_planar(1.0, 2.0, 0.1)
    b = matrix_from_planar(1.3, 2.4, 0.1 - np.deg2rad(3))
    b[2, 3] = 1.2  # height only counts in 6-DOF
    assert pose_errors(a, b, planar=True) == pytest.approx((0.5, 3.0))
    pos, rot = pose_errors(a, b, planar=False)
    assert pos == pytest.approx(math.sqrt(0.25 + 1.44)) and rot == pytest.approx(3.0)
    assert all(math.isnan(v) for v in pose_errors(a, None, planar=True))


def test_run_feeds_frames_and_observations_alike(room_map: ColorPointMap) -> None:
    poses = route(5)
    steps = frame_steps(poses, poses)
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(poses[0])
    seen: list[int] = []
    records = run(loc, steps, lambda r, s: seen.append(r.iteration))
    assert seen == [0, 1, 2, 3, 4] and [r.points for r in records] == [CONFIG.points] * 5
    # a step without a reading predicts only; the record says so
    records = run(loc, [Step(0.6, poses[-1], None, poses[-1])])
    assert records[0].points == 0 and records[0].iteration == 5


def test_summary_schema_and_odometry_figure(room_map: ColorPointMap) -> None:
    poses = route(12)
    odom = poses.copy()
    odom[:, 0, 3] += np.linspace(0, 0.2, len(poses))  # dead reckoning drifts 20 cm along x
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(poses[0])
    records = run(loc, frame_steps(poses, odom))
    s = run_summary(records, loc, source="room", frames=12, mode="tracking", T_odom=odom, groundtruth=poses,
                    T_map_base_start=poses[0], index_build_s=0.1, wall_s=1.0)
    expected = float(np.sqrt(np.mean(np.linspace(0, 0.2, 12) ** 2)))
    assert s["odometry_ate_rmse_m"] == pytest.approx(expected)
    assert s["ate_rmse_m"] < expected / 3  # the filter beats its odometry
    assert s["iterations"] == s["frames"] == 12 and s["predict_only_frames"] == 0
    assert s["index"] == {"name": "grid", "build_s": 0.1, "map_points": len(room_map)}
    assert s["executor"] == {"name": "serial", "threads": 1}
    assert s["config"]["particles"] == CONFIG.particles and "rot_rmse_deg" in s
    assert odometry_ate(odom, poses[0], np.full_like(poses, np.nan), True) is None


def test_timing_summary_is_the_median_of_whole_iterations(room_map: ColorPointMap) -> None:
    poses = route(3)
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(poses[0])
    records = run(loc, frame_steps(poses, poses))
    t = timing_summary(records)
    totals = [sum(r.timings_ms[p] for p in PHASES) for r in records]  # the filter's phases, not "sample"
    assert t["iteration_ms_median"] == pytest.approx(float(np.median(totals)))
    assert set(t["phase_ms_median"]) == {"predict", "correct", "estimate", "resample"}


def test_run_writer_appends_each_frame_as_it_comes(tmp_path, room_map: ColorPointMap) -> None:
    poses = route(4)
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(poses[0])
    run_dir = new_run_folder(tmp_path)
    assert (tmp_path / "latest").resolve() == run_dir.resolve()
    with RunWriter(run_dir) as writer:
        def check(record, step) -> None:
            writer.write(record, step)
            lines = (run_dir / "iterations.jsonl").read_text().splitlines()
            assert len(lines) == record.iteration + 1  # flushed before the next frame
        records = run(loc, frame_steps(poses, poses), check)
    estimate = read_tum(run_dir / "trajectory.txt")
    np.testing.assert_allclose(estimate.poses, np.stack([r.T_map_base for r in records]), atol=1e-6)
    np.testing.assert_allclose(read_tum(run_dir / "groundtruth.txt").poses, poses, atol=1e-6)
    line = json.loads((run_dir / "iterations.jsonl").read_text().splitlines()[0])
    assert line["iteration"] == 0 and line["points"] == CONFIG.points
    write_json(run_dir / "summary.json", {"value": float("nan"), "array": np.arange(2)})
    assert json.loads((run_dir / "summary.json").read_text()) == {"value": None, "array": [0, 1]}
