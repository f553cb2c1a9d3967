"""A user's own ground robot from the command line: ``sim export`` writes the simulated apartment as such a
robot records it (TUM layout, camera 0.6 m up pitched 10 deg down, camera ground truth, base odometry, the
mount in a file), and ``map build`` / ``localize`` / ``eval`` run on it as a user would type them, z-up and
y-up. The cases that used to exit 0 with metres of error must now track, or stop naming the fix."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rgbd_mcl.cli import joined_values, main

FRAMES = 30
FAST = ("--particles", "60", "--points", "150")


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def ok(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    code, out, err = cli(capsys, *argv)
    assert code == 0, err
    return out


def stops(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    code, out, err = cli(capsys, *argv)
    assert code == 2, out + err
    lines = err.strip().splitlines()
    assert lines[-1].startswith("rgbd-mcl: error: ") and "Traceback" not in err
    return lines[-1]


@pytest.fixture(scope="module")
def exports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The quick route's first frames at 160x120, exported z-up and y-up, each with a map built from it."""
    root = tmp_path_factory.mktemp("robot")
    out: dict[str, Path] = {}
    for up in ("z", "y"):
        folder = root / f"{up}-up"
        assert main(["sim", "export", str(folder), "--frames", str(FRAMES), "--stride", "4", "--no-map",
                     "--up", up, "-q"]) == 0
        mount = folder / "base_to_camera.txt"
        assert main(["map", "build", str(folder), "--base-to-camera", str(mount), "-o", str(folder / "map.ply"),
                     "-q"]) == 0
        out[up] = folder
    return out


def localize(folder: Path, out: Path, *extra: str) -> list[str]:
    return ["localize", str(folder), "--map", str(folder / "map.ply"), "--odometry", str(folder / "odometry.txt"),
            "--out", str(out), "-q", *FAST, *extra]


def summary_of(out: Path) -> dict:
    return json.loads((out / "latest" / "summary.json").read_text())


@pytest.mark.parametrize("up", ["z", "y"])
@pytest.mark.parametrize("state", ["planar", "6dof"])
def test_the_ground_robot_tracks_with_its_mount(exports, tmp_path, capsys, up: str, state: str) -> None:
    folder = exports[up]
    text = ok(capsys, *localize(folder, tmp_path / "runs", "--base-to-camera", folder / "base_to_camera.txt",
                                "--state", state, "--up", up))
    assert "camera frame" in text and "the camera is the base" not in text
    s = summary_of(tmp_path / "runs")
    assert s["ate_rmse_m"] < 0.03, s["ate_rmse_m"]
    assert s["inputs"]["mount"] == "--base-to-camera" and s["inputs"]["up"] == up
    assert s["inputs"]["groundtruth_frame"] == "camera"
    assert s["inputs"]["groundtruth"] == str(folder / "groundtruth.txt")  # the default file, recorded
    assert s["inputs"]["depth_scale"] == 5000.0 and s["inputs"]["intrinsics"]["width"] == 160
    # the camera's estimate, in the map's own (here maybe y-up) frame, scored by `eval` against the file
    run = (tmp_path / "runs" / "latest").resolve()
    ok(capsys, "eval", run / "trajectory_camera.txt", folder / "groundtruth.txt", "--up", up,
       "--json", tmp_path / "e.json")
    figures = json.loads((tmp_path / "e.json").read_text())
    assert figures["ate_rmse_m"] < 0.03 and figures["yaw_rmse_deg"] < 2.0
    # trajectory.txt holds the base: 0.6 m below the camera along the map's up axis
    base = np.loadtxt(run / "trajectory.txt")[:, 1:4]
    camera = np.loadtxt(run / "trajectory_camera.txt")[:, 1:4]
    axis = "xyz".index(up)
    np.testing.assert_allclose(camera[:, axis] - base[:, axis], 0.6, atol=0.03)


def test_the_camera_taken_for_the_base_stops_instead_of_metres_of_error(exports, tmp_path, capsys) -> None:
    folder = exports["z"]
    for state in ("planar", "6dof"):  # base odometry against the camera's ground truth: other axes
        line = stops(capsys, *localize(folder, tmp_path / "runs", "--state", state))
        assert "odometry moves" in line and "--base-to-camera" in line
    # odometry of the camera (simulated from its ground truth) agrees, but a planar camera is not level
    ok(capsys, "odometry", "simulate", folder / "groundtruth.txt", "-o", tmp_path / "camera_odometry.txt")
    args = localize(folder, tmp_path / "runs")
    args[args.index("--odometry") + 1] = str(tmp_path / "camera_odometry.txt")
    line = stops(capsys, *args)
    assert "tilted 100 deg" in line and "--state 6dof" in line and "--base-to-camera" in line
    assert not (tmp_path / "runs").exists()  # each refused by the checks before the run: no run folder


def test_a_y_up_recording_without_up_stops_naming_up(exports, tmp_path, capsys) -> None:
    folder = exports["y"]
    line = stops(capsys, *localize(folder, tmp_path / "runs", "--base-to-camera", folder / "base_to_camera.txt"))
    assert "tilted 90 deg" in line and "--up" in line
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize(("mount", "said"), [
    ("150 0 0.6 0 0 0 1", "puts the camera 150 m from the base"),
    ("1e300 0 0 0 0 0 1", "puts the camera 1e+300 m from the base"),
])
def test_a_mount_off_the_robot_stops_naming_the_option(exports, tmp_path, capsys, mount: str, said: str) -> None:
    """1e300 m ran on into overflow warnings and ended naming motion.trans_per_m (calibrate: after its fits)."""
    folder = exports["z"]
    for argv in (localize(folder, tmp_path / "runs", "--base-to-camera", mount),
                 ["calibrate", folder, "--map", folder / "map.ply", "-o", tmp_path / "c.yaml",
                  "--base-to-camera", mount]):
        code, out, err = cli(capsys, *argv)
        assert code == 2 and err == f"rgbd-mcl: error: --base-to-camera: T_base_camera {said}; expected a mount on " \
                                    "the robot, within 100 m\n", out + err
    assert not (tmp_path / "runs").exists() and not (tmp_path / "c.yaml").exists()


def test_values_that_start_with_a_minus_are_taken_as_typed(exports, tmp_path, capsys) -> None:
    """`--up -z`, `--origin -1,0,0` and `--scale-translation -1e-3` ended "expected one argument" (argparse
    takes them for options) though the help offers -z; only the `--up=-z` spelling worked."""
    folder = exports["z"]
    truth = folder / "groundtruth.txt"
    ok(capsys, "eval", truth, truth, "--up", "-z", "--json", tmp_path / "e.json")
    assert json.loads((tmp_path / "e.json").read_text())["ate_rmse_m"] == 0.0
    assert "-1 0 0 m subtracted" in ok(capsys, "map", "convert", folder / "map.ply", "-o", tmp_path / "m.npz",
                                       "--origin", "-1,0,0")
    ok(capsys, "odometry", "simulate", truth, "-o", tmp_path / "o.txt", "--noise-scale", "0",
       "--scale-translation", "-1e-3")
    ok(capsys, "eval", tmp_path / "o.txt", truth, "--json", tmp_path / "o.json")
    assert json.loads((tmp_path / "o.json").read_text())["ate_rmse_m"] > 0.0
    code, _, err = cli(capsys, "eval", truth, truth, "--up", "-q")  # an option stays an option
    assert code == 2 and "argument --up: expected one argument" in err
    # after "--" every word is a positional, "-1.txt" included
    assert joined_values(["eval", "--", "-1.txt", "gt.txt"]) == ["eval", "--", "-1.txt", "gt.txt"]


def test_ground_truth_of_the_base_is_read_as_such(exports, tmp_path, capsys) -> None:
    folder = exports["z"]
    mount = folder / "base_to_camera.txt"
    # the same file claimed to be the base's: the odometry no longer matches it, and the run says so
    line = stops(capsys, *localize(folder, tmp_path / "runs", "--base-to-camera", mount,
                                   "--groundtruth-frame", "base"))
    assert "odometry moves" in line and "--groundtruth-frame" in line


def test_map_build_at_the_wrong_depth_scale_stops_with_the_right_one(exports, tmp_path, capsys) -> None:
    folder = exports["z"]
    line = stops(capsys, "map", "build", folder, "--base-to-camera", folder / "base_to_camera.txt",
                 "--depth-scale", "1000", "-o", tmp_path / "m.ply", "-q")
    assert "--depth-scale 5000" in line
    assert not (tmp_path / "m.ply").exists()


def test_groundtruth_is_found_in_the_dataset_folder_too(exports, tmp_path, capsys, monkeypatch) -> None:
    folder = exports["z"]
    monkeypatch.chdir(tmp_path)
    mount = folder / "base_to_camera.txt"
    ok(capsys, *localize(folder, tmp_path / "runs", "--base-to-camera", mount, "--groundtruth", "groundtruth.txt"))
    assert summary_of(tmp_path / "runs")["inputs"]["groundtruth"] == str(folder / "groundtruth.txt")
    line = stops(capsys, *localize(folder, tmp_path / "runs", "--base-to-camera", mount,
                                   "--groundtruth", "nothing.txt"))
    assert str(tmp_path) in line and str(folder / "nothing.txt") in line


def test_config_replays_the_inputs_of_a_summary(exports, tmp_path, capsys) -> None:
    folder = exports["z"]
    ok(capsys, *localize(folder, tmp_path / "a", "--base-to-camera", folder / "base_to_camera.txt",
                         "--state", "6dof"))
    first = summary_of(tmp_path / "a")
    summary = (tmp_path / "a" / "latest" / "summary.json").resolve()
    text = ok(capsys, "localize", folder, "--map", folder / "map.ply", "--out", tmp_path / "b", "-q",
              "--config", summary)
    assert "replays --odometry" in text and "--base-to-camera" in text and "not replayed: DATASET" in text
    again = summary_of(tmp_path / "b")
    assert again["inputs"]["T_base_camera"] == first["inputs"]["T_base_camera"]
    assert again["ate_rmse_m"] == first["ate_rmse_m"] and again["state"] == "6dof"


def test_a_run_given_relative_paths_replays_from_another_folder(exports, tmp_path, capsys, monkeypatch) -> None:
    # the summary recorded 'robot/odometry.txt' as typed: replayed elsewhere it named no file
    folder = exports["z"]
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "robot").symlink_to(folder)
    monkeypatch.chdir(tmp_path / "a")
    ok(capsys, "localize", "robot", "--map", "robot/map.ply", "--odometry", "robot/odometry.txt",
       "--base-to-camera", "robot/base_to_camera.txt", "--out", "runs", "-q", *FAST)
    monkeypatch.chdir(tmp_path)
    summary = tmp_path / "a" / "runs" / "latest" / "summary.json"
    text = ok(capsys, "localize", folder, "--map", folder / "map.ply", "--out", tmp_path / "b", "-q",
              "--config", summary)
    assert all(flag in text.split("not replayed")[0] for flag in ("--odometry", "--groundtruth", "--base-to-camera"))
    trajectories = [(run / "latest" / "trajectory.txt").read_bytes() for run in (tmp_path / "a" / "runs",
                                                                                  tmp_path / "b")]
    assert trajectories[0] == trajectories[1]


def test_a_replayed_summary_is_the_run_byte_for_byte(exports, tmp_path, capsys) -> None:
    """Every option that changes the trajectory comes back from the summary: the index, the depth limit
    (its config, a LocalizerConfig's document) and the start's spread (its inputs), which a replay used to
    leave at their defaults; the strategy and threads too."""
    folder = exports["z"]
    ok(capsys, *localize(folder, tmp_path / "a", "--base-to-camera", folder / "base_to_camera.txt",
                         "--index", "lookup", "--max-depth", "1.5", "--init-sigma", "0.05 0.05 0.05", "--seed", "3",
                         "--strategy", "pool", "--threads", "2"))
    summary = (tmp_path / "a" / "latest" / "summary.json").resolve()
    text = ok(capsys, "localize", folder, "--map", folder / "map.ply", "--out", tmp_path / "b", "-q",
              "--config", summary)
    assert "--init-sigma" in text
    trajectories = [(tmp_path / run / "latest" / "trajectory.txt").read_bytes() for run in ("a", "b")]
    assert trajectories[0] == trajectories[1]
    replayed = summary_of(tmp_path / "b")
    assert replayed["index"]["name"] == "lookup" and replayed["executor"] == {"name": "pool", "threads": 2}
    assert replayed["config"] == summary_of(tmp_path / "a")["config"] and replayed["config"]["max_depth"] == 1.5


@pytest.mark.parametrize("key, value, expected", [
    ("depth_scale", "5000", "depth units per metre, from 1"), ("depth_scale", -1, "depth units per metre, from 1"),
    ("up", "sideways", "one of x, y, z"), ("global", "no", "true or false"), ("odometry", ["a"], "text"),
    ("groundtruth_frame", 3, "'camera' or 'base'"), ("kind", "zip", "one of tum"),
])
def test_a_summary_whose_inputs_have_the_wrong_kind_is_refused_by_key(exports, tmp_path, capsys, key, value,
                                                                       expected) -> None:
    folder = exports["z"]
    edited = tmp_path / "summary.json"
    edited.write_text(json.dumps({"config": {}, "inputs": {"dataset": str(folder), key: value}}))
    line = stops(capsys, "localize", folder, "--map", folder / "map.ply", "--out", tmp_path / "runs", "-q",
                 "--config", edited)
    assert f"inputs.{key}: expected {expected}" in line and str(edited) in line
    assert not (tmp_path / "runs").exists()  # refused before the run folder


@pytest.mark.parametrize("key, value, expected", [
    ("index", "kdtree", "one of grid, octree"), ("max_depth", 0, "a value >= 0.1"), ("threads", 1.5, "a whole number"),
    ("strategy", "gpu", "one of serial"), ("recovery", [], "a mapping of RecoveryConfig fields or null"),
])
def test_a_summary_whose_config_has_the_wrong_kind_is_refused_by_key(exports, tmp_path, capsys, key, value,
                                                                     expected) -> None:
    folder = exports["z"]
    edited = tmp_path / "summary.json"
    edited.write_text(json.dumps({"config": {key: value}, "inputs": {"dataset": str(folder)}}))
    line = stops(capsys, "localize", folder, "--map", folder / "map.ply", "--out", tmp_path / "runs", "-q",
                 "--config", edited)
    assert f"{edited}: config.{key}: expected {expected}" in line
    assert not (tmp_path / "runs").exists()  # refused before the run folder


def test_no_progress_bar_when_stderr_is_not_a_terminal(exports, tmp_path, capsys) -> None:
    folder = exports["z"]
    args = [a for a in localize(folder, tmp_path / "runs", "--base-to-camera", folder / "base_to_camera.txt")
            if a != "-q"]
    code, _, err = cli(capsys, *args)
    assert code == 0 and "localizing" not in err and "frame/s" not in err


def test_eval_of_an_empty_trajectory_says_so_instead_of_blaming_the_clocks(exports, tmp_path, capsys) -> None:
    empty = tmp_path / "empty.txt"
    empty.write_text("# timestamp tx ty tz qx qy qz qw\n")
    line = stops(capsys, "eval", empty, exports["z"] / "groundtruth.txt")
    assert "holds no poses" in line and "clocks" not in line


def test_help_states_units_defaults_presets_and_layouts(capsys) -> None:
    for argv in (["localize", "--help"], ["map", "build", "--help"], ["sim", "export", "--help"]):
        assert main(argv) == 0  # the boundary returns --help's status
        text = " ".join(capsys.readouterr().out.split())
        assert "default" in text
        if argv[0] != "sim":
            for word in ("tum-fr1", "tum-fr3", "xtion", "fx fy cx cy", "x y z qx qy qz qw", "4x4 matrix",
                         "units per metre"):
                assert word in text, (argv, word)
    assert main(["demo", "--help"]) == 0
    assert "-q, --quiet" in capsys.readouterr().out


def test_a_wrong_intrinsics_name_lists_the_presets_and_layouts(exports, tmp_path, capsys) -> None:
    folder = exports["z"]
    line = stops(capsys, *localize(folder, tmp_path / "runs", "--intrinsics", "tum-fr9"))
    assert "'tum-fr9' is neither a preset (tum-default, tum-fr1" in line and "fx fy cx cy" in line


def test_sim_export_slip_writes_odometry_that_slips_off(tmp_path, capsys) -> None:
    from rgbd_mcl.trajectory import read_tum

    ends = {}
    for name, extra in (("clean", []), ("slip", ["--slip"])):
        folder = tmp_path / name
        assert main(["sim", "export", str(folder), "--stride", "8", "--no-map", "-q", *extra]) == 0
        line = capsys.readouterr().out
        assert ("(wheel slip)" in line) == (name == "slip")
        odom, truth = read_tum(folder / "odometry.txt"), read_tum(folder / "groundtruth.txt")
        ends[name] = float(line.split("odometry ends ")[1].split(" cm")[0])
        assert len(odom) == len(truth) == 142
    assert ends["slip"] > 1.5 * ends["clean"]  # the quick route: 45 cm against 20 cm
