import json

import numpy as np
import pytest
from plyfile import PlyData

from rgbd_mcl.cli import main
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.sim import mapping
from rgbd_mcl.sim.mapping import CachedMap


def tiny_map():
    rng = np.random.default_rng(0)
    return ColorPointMap.from_rgb(rng.uniform(0, 2, (100, 3)), rng.integers(0, 255, (100, 3), dtype=np.uint8))


def test_map_build_writes_ply(tmp_path, monkeypatch, capsys):
    calls = []

    def fake(config, cache_dir=None, use_cache=True, progress=False, workers=None):
        calls.append(config)
        return CachedMap(tiny_map(), None, False)

    monkeypatch.setattr(mapping, "apartment_map_cached", fake)
    out = tmp_path / "sub" / "map.ply"
    assert main(["map", "build", "--sim", "-o", str(out), "--voxel", "0.05", "-q"]) == 0
    assert calls[0].voxel == 0.05
    vertex = PlyData.read(str(out))["vertex"]
    assert vertex.count == 100
    np.testing.assert_allclose(
        np.stack([vertex["x"], vertex["y"], vertex["z"]], 1), tiny_map().xyz, atol=1e-6
    )
    assert "100 points" in capsys.readouterr().out


def test_map_build_without_source_is_an_error(tmp_path, capsys):
    assert main(["map", "build", "-o", str(tmp_path / "m.ply")]) == 2
    assert "DATASET or --sim" in capsys.readouterr().err


def test_demo_quick_localizes_and_writes_a_results_folder(tmp_path):
    out = tmp_path / "results"
    summary_copy = tmp_path / "summary.json"
    args = ["demo", "--quick", "--iterations", "40", "--out", str(out), "--cache-dir", str(tmp_path / "cache"),
            "--json", str(summary_copy)]
    assert main(args) == 0
    latest = out / "latest"
    assert latest.is_symlink() and latest.resolve().parent == out.resolve()
    assert {p.name for p in latest.iterdir()} == {
        "map.ply", "map_topdown.png", "topdown.png", "errors.png", "particles.npz", "summary.json", "iterations.jsonl",
        "trajectory.txt", "groundtruth.txt", "odometry.txt", "trajectory_camera.txt", "groundtruth_camera.txt"}
    summary = json.loads((latest / "summary.json").read_text())
    assert summary == json.loads(summary_copy.read_text())
    for field in ("ate_rmse_m", "ate_max_m", "yaw_rmse_deg", "odometry_ate_rmse_m", "iterations", "particles",
                  "points", "index", "executor", "seed", "source", "mode", "wall_s", "iteration_ms_median", "iteration_ms_mean",
                  "phase_ms_median", "hz", "config"):
        assert field in summary, field
    assert summary["status"] == "done" and summary["iterations"] == 40
    # 40 iterations drift the odometry by only about 1.3 cm, so the bounds are tight (measured: 0.45 cm)
    assert summary["ate_rmse_m"] < 0.01 and summary["ate_rmse_m"] < summary["odometry_ate_rmse_m"] / 2
    assert set(summary["phase_ms_median"]) == {"predict", "correct", "estimate", "resample"}
    assert len([ln for ln in (latest / "trajectory.txt").read_text().splitlines() if not ln.startswith("#")]) == 40
    assert PlyData.read(str(latest / "map.ply"))["vertex"].count == summary["world"]["map"]["points"]


@pytest.mark.parametrize("option, value", [("--seed", "-1"), ("--seed", "1_0"), ("--camera-pitch", "400"),
                                           ("--camera-pitch", "nan"), ("--camera-height", "0"),
                                           ("--camera-height", "30"), ("--frames", "1"), ("--every", "0"),
                                           ("--stride", "1000"), ("--odometry-noise", "11"), ("--voxel", "5")])
def test_sim_export_options_are_range_checked_before_anything_is_written(tmp_path, capsys, option, value):
    from rgbd_mcl.cli import main

    assert main(["sim", "export", str(tmp_path / "out"), option, value]) == 2
    assert option in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
