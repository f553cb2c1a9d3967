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


def test_sim_building_repeats_the_apartment_over_storeys(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(mapping, "apartment_map_cached", lambda config, cache_dir=None: CachedMap(tiny_map(), None, True))
    out = tmp_path / "block.ply"
    assert main(["sim", "building", "-o", str(out), "--floors", "3", "--units", "2"]) == 0
    vertex = PlyData.read(str(out))["vertex"]
    xyz = np.stack([vertex["x"], vertex["y"], vertex["z"]], 1)
    unit = tiny_map().xyz
    assert len(xyz) == 6 * len(unit)
    np.testing.assert_allclose(xyz[: len(unit)], unit, atol=1e-6)  # unit (0, 0) where the apartment is
    step = unit[:, 0].max() - unit[:, 0].min() + 0.5
    np.testing.assert_allclose(xyz[len(unit): 2 * len(unit)], unit + [step, 0, 0], atol=1e-5)
    np.testing.assert_allclose(xyz[-len(unit):], unit + [step, 0, 6.0], atol=1e-5)  # storey 3, unit 2
    assert "3 storeys x 2 apartments, 600 points" in capsys.readouterr().out
    assert main(["sim", "building", "-o", str(out)]) == 2  # never overwritten
    assert main(["sim", "building", "-o", str(tmp_path / "block.xyz")]) == 2
    capsys.readouterr()
    # the budget was not asked: 10 million points were built under a budget of 100 MB
    assert main(["--memory-budget", "40K", "sim", "building", "-o", str(tmp_path / "big.ply"), "--floors", "30",
                 "--units", "30"]) == 2
    assert ("--floors 30 --units 30: 90,000 points, about 5,760,000 bytes to build and write; more than the memory "
            "budget of 40,960 bytes") in capsys.readouterr().err
    assert not (tmp_path / "big.ply").exists()


def test_map_convert_downsamples_and_changes_format(tmp_path, capsys):
    from rgbd_mcl.map.io import read_map, write_map

    rng = np.random.default_rng(1)
    dense = ColorPointMap.from_rgb(rng.uniform(0, 1, (5000, 3)), rng.integers(0, 255, (5000, 3), dtype=np.uint8))
    write_map(tmp_path / "scan.ply", dense)
    assert main(["map", "convert", str(tmp_path / "scan.ply"), "-o", str(tmp_path / "m.npz"), "--voxel", "0.25"]) == 0
    got = read_map(tmp_path / "m.npz")
    want = dense.voxel_downsample(0.25)
    np.testing.assert_array_equal(got.xyz, want.xyz)
    np.testing.assert_array_equal(got.hsv, want.hsv)
    assert "5,000 points, 64 after 0.25 m voxels" in capsys.readouterr().out
    assert main(["map", "convert", str(tmp_path / "scan.ply"), "-o", str(tmp_path / "m.npz")]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["map", "convert", str(tmp_path / "none.ply"), "-o", str(tmp_path / "n.ply")]) == 2
    assert main(["map", "convert", str(tmp_path / "scan.ply"), "-o", str(tmp_path / "n.ply"), "--voxel", "0"]) == 2


def test_an_interrupted_export_is_a_valid_shorter_recording(tmp_path, monkeypatch, capsys):
    """Its index and trajectory files were written after the last frame: Ctrl-C left PNGs and no rgb.txt."""
    from rgbd_mcl.datasets import open_dataset
    from rgbd_mcl.sim import export

    real = export.render_frames

    def three_then_ctrl_c(*args, **kwargs):
        for i, frame in enumerate(real(*args, **kwargs)):
            if i == 3:
                raise KeyboardInterrupt
            yield frame

    monkeypatch.setattr(export, "render_frames", three_then_ctrl_c)
    folder = tmp_path / "rec"
    assert main(["sim", "export", str(folder), "--frames", "10", "--stride", "8", "-q"]) == 130
    assert "holds the frames written before the interrupt (a shorter recording, without map.ply)" in (
        capsys.readouterr().err)
    recording = open_dataset(folder)
    assert len(recording) == 3 and len(list(recording.frames())) == 3
    assert np.isfinite(recording.groundtruth()).all() and len(recording.odometry()) == 3
