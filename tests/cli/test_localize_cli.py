"""``rgbd-mcl localize``, ``eval`` and ``odometry simulate`` run in-process on a ray-cast room written
as a TUM folder; bad input must give exit code 2 and one line, no traceback."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from rgbd_mcl.cli import main
from rgbd_mcl.datasets.odometry import simulate_odometry
from rgbd_mcl.errors import DatasetError
from rgbd_mcl.map.io import write_map
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.trajectory import Trajectory, read_tum, write_tum
from tests.builders import T_BC, K, render, route

N = 20


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory, room_map: ColorPointMap) -> dict[str, Path]:
    """A TUM folder (depth in millimetres, camera = base) and the room's map as PLY."""
    root = tmp_path_factory.mktemp("cli")
    seq = root / "room"
    (seq / "rgb").mkdir(parents=True)
    (seq / "depth").mkdir()
    T_world_camera = route(N) @ T_BC
    stamps = 1.0 + 0.1 * np.arange(N)
    rgb_lines, depth_lines = [], []
    for i, (t, T) in enumerate(zip(stamps, T_world_camera, strict=True)):
        depth, rgb = render(T)
        Image.fromarray(rgb, "RGB").save(seq / f"rgb/{i:03d}.png")
        Image.fromarray(np.round(depth * 1000.0).astype(np.uint16)).save(seq / f"depth/{i:03d}.png")
        rgb_lines.append(f"{t:.6f} rgb/{i:03d}.png")
        depth_lines.append(f"{t + 0.002:.6f} depth/{i:03d}.png")
    (seq / "rgb.txt").write_text("# colour\n" + "\n".join(rgb_lines) + "\n")
    (seq / "depth.txt").write_text("# depth\n" + "\n".join(depth_lines) + "\n")
    (seq / "intrinsics.txt").write_text(f"{K.fx} {K.fy} {K.cx} {K.cy} {K.width} {K.height}\n")
    write_tum(seq / "groundtruth.txt", Trajectory(stamps, T_world_camera))
    write_map(root / "map.ply", room_map)
    write_map(root / "map_mm.ply", ColorPointMap(room_map.xyz * 1000.0, room_map.hsv))
    grey = root / "grey.npz"
    np.savez(grey, xyz=room_map.xyz)
    return {"root": root, "seq": seq, "map": root / "map.ply", "map_mm": root / "map_mm.ply", "grey": grey}


def run_ok(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def test_simulate_localize_and_evaluate(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    seq, root = files["seq"], files["root"]
    odom = root / "odom.txt"
    out = run_ok(
        capsys,
        "odometry",
        "simulate",
        str(seq / "groundtruth.txt"),
        "-o",
        str(odom),
        "--seed",
        "1",
        "--scale-translation",
        "0.1",
        "--drift-axis",
        "0 -1 0",
    )
    assert "odometry: 20 poses" in out and len(read_tum(odom)) == N

    inputs = ("localize", str(seq), "--map", str(files["map"]), "--odometry", str(odom), "--depth-scale", "1000")
    out = run_ok(
        capsys,
        *inputs,
        "--state",
        "6dof",
        "--particles",
        "200",
        "--points",
        "150",
        "--seed",
        "3",
        "--motion",
        "trans_per_m=0.1,rot_per_m=0.1",
        "--out",
        str(root / "runs"),
        "--json",
        str(root / "s.json"),
        "-q",
    )
    assert "tracking from the first ground-truth pose" in out and "ATE RMSE" in out
    run = (root / "runs" / "latest").resolve()
    estimate = read_tum(run / "trajectory.txt")
    assert len(estimate) == N
    np.testing.assert_allclose(estimate.timestamps, 1.0 + 0.1 * np.arange(N))
    summary = json.loads((run / "summary.json").read_text())
    assert summary == json.loads((root / "s.json").read_text())
    assert summary["status"] == "done" and summary["frames"] == N
    assert summary["ate_rmse_m"] < 0.05
    assert summary["config"]["particles"] == 200 and summary["config"]["motion"]["trans_per_m"] == 0.1
    assert len((run / "iterations.jsonl").read_text().splitlines()) == N

    out = run_ok(
        capsys,
        "eval",
        str(run / "trajectory.txt"),
        str(seq / "groundtruth.txt"),
        "--json",
        str(root / "e.json"),
    )
    assert "ATE  RMSE" in out and "RPE" in out
    figures = json.loads((root / "e.json").read_text())
    assert figures["ate_rmse_m"] == pytest.approx(summary["ate_rmse_m"], rel=1e-9)
    assert figures["matched"] == N
    out = run_ok(capsys, "eval", str(odom), str(seq / "groundtruth.txt"), "--align", "sim3")
    assert "sim3 alignment" in out

    # a run's summary.json is a valid --config: the same configuration again
    run_ok(capsys, *inputs, "--config", str(run / "summary.json"), "--out", str(root / "runs2"), "-q")
    again = json.loads(((root / "runs2" / "latest").resolve() / "summary.json").read_text())
    assert again["config"] == summary["config"] and again["ate_rmse_m"] == summary["ate_rmse_m"]
    # ... and so is the same section as YAML
    (root / "run.yaml").write_text(yaml.safe_dump({"config": summary["config"]}))
    run_ok(capsys, *inputs, "--config", str(root / "run.yaml"), "--out", str(root / "runs3"), "-q")
    again = json.loads(((root / "runs3" / "latest").resolve() / "summary.json").read_text())
    assert again["config"] == summary["config"] and again["ate_rmse_m"] == summary["ate_rmse_m"]
    # every run has its filter state and, with matplotlib, its plots
    assert {"particles.npz", "topdown.png", "errors.png"} <= {p.name for p in run.iterdir()}
    assert 0.0 <= summary["covariance_2sigma_fraction"] <= 1.0 and summary["nees_mean"] > 0


def bad(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert code == 2, (out, err)
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("rgbd-mcl: error:")]
    assert len(lines) == 1, err
    return lines[0]


def test_bad_input_is_one_line_and_exit_code_2(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    seq, root = files["seq"], files["root"]
    gt = str(seq / "groundtruth.txt")
    common = ["--depth-scale", "1000", "--odometry", gt, "--state", "6dof", "--out", str(tmp_path), "-q"]
    assert "no such dataset" in bad(
        capsys, "localize", str(tmp_path / "nope"), "--map", str(files["map"]), *common
    )
    assert "millimetres" in bad(capsys, "localize", str(seq), "--map", str(files["map_mm"]), *common)
    assert "--no-color" in bad(capsys, "localize", str(seq), "--map", str(files["grey"]), *common)
    assert "no such map file" in bad(capsys, "localize", str(seq), "--map", str(root / "none.ply"), *common)
    assert "expected 7 finite numbers" in bad(
        capsys, "localize", str(seq), "--map", str(files["map"]), *common, "--init", "1 2 3"
    )
    far = "40 0 1 0 0 0 1"
    assert "does not overlap" in bad(
        capsys, "localize", str(seq), "--map", str(files["map"]), *common, "--init", far
    )
    # (a 6-DOF --global is a ground robot's search now, not an error)
    assert "--min-particles/--max-particles" in bad(
        capsys, "localize", str(seq), "--map", str(files["map"]), *common, "--global", "--min-particles", "900",
        "--max-particles", "300"
    )
    no_odom = [a for a in common if a not in ("--odometry", gt)]
    assert "no odometry" in bad(capsys, "localize", str(seq), "--map", str(files["map"]), *no_odom)
    assert "--motion.trans: unknown key" in bad(
        capsys, "localize", str(seq), "--map", str(files["map"]), *common, "--motion", "trans=1"
    )
    assert "no such trajectory file" in bad(capsys, "eval", str(tmp_path / "x.txt"), gt)
    assert "--drift-axis" in bad(
        capsys, "odometry", "simulate", gt, "-o", str(tmp_path / "o.txt"), "--drift-axis", "1 2"
    )
    assert "--drift-axis: expected 3 numbers, got '0 0 1_0'" in bad(  # float() reads 1_0 as 10
        capsys, "odometry", "simulate", gt, "-o", str(tmp_path / "o.txt"), "--drift-axis", "0 0 1_0"
    )


def test_calibrate_writes_a_config_that_localize_takes_and_never_overwrites(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    seq, root = files["seq"], files["root"]
    odom = root / "calibration-odom.txt"
    run_ok(capsys, "odometry", "simulate", str(seq / "groundtruth.txt"), "-o", str(odom), "--seed", "2")
    config = root / "room.yaml"
    common = [str(seq), "--map", str(files["map"]), "--depth-scale", "1000", "--odometry", str(odom),
              "--particles", "50", "--points", "100", "--every", "4", "--runs", "1", "--state", "6dof"]
    out = run_ok(capsys, "calibrate", *common, "-o", str(config))
    assert f"wrote {config}" in out and "runs' best log score" in out
    document = yaml.safe_load(config.read_text())
    sensor = document["config"]["sensor"]
    assert 0.0 < sensor["map_sigma"] < 0.02 and sensor["effective_points"] > 0 and "motion" in document["config"]
    assert len(document["calibration"]["runs"]) == 15  # 5 temperings x 3 colour noises, one run each
    assert len(document["calibration"]["process_runs"]) == 4  # and 4 process noises before them
    assert len(document["config"]["regeneration_sigma"]) == 3
    # a hand-held camera (the camera is the base): a global start would put it on the floor
    assert "global starts not checked: the camera is the base" in out
    assert document["calibration"]["search"]["checked"] is False
    run_ok(capsys, "localize", str(seq), "--map", str(files["map"]), "--depth-scale", "1000", "--odometry",
           str(odom), "--config", str(config), "--particles", "50", "--out", str(root / "calibrated-runs"), "-q")
    summary = json.loads((root / "calibrated-runs" / "latest" / "summary.json").read_text())
    assert summary["config"]["sensor"]["effective_points"] == sensor["effective_points"]

    before = config.read_bytes()
    assert main(["calibrate", *common, "-o", str(config)]) == 2  # an existing file is never overwritten
    assert "exists" in capsys.readouterr().err and config.read_bytes() == before
    no_truth = root / "no-truth"
    no_truth.mkdir()
    for name in ("rgb", "depth"):
        (no_truth / name).symlink_to(seq / name)
    for name in ("rgb.txt", "depth.txt", "intrinsics.txt"):
        (no_truth / name).write_bytes((seq / name).read_bytes())
    assert main(["calibrate", str(no_truth), *common[1:], "-o", str(root / "other.yaml")]) == 2
    err = capsys.readouterr().err
    assert "ground truth" in err and len(err.strip().splitlines()) == 1


def test_every_output_is_checked_before_the_run_folder_exists(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    seq = files["seq"]
    out = tmp_path / "runs"
    common = ["localize", str(seq), "--map", str(files["map"]), "--depth-scale", "1000", "--odometry",
              str(seq / "groundtruth.txt"), "--out", str(out), "-q"]
    taken = tmp_path / "taken.rrd"
    taken.write_text("a user's file")
    not_a_folder = tmp_path / "file"
    not_a_folder.write_text("x")
    for option, value, said in (("--rerun", taken, "exists"), ("--rerun", not_a_folder / "r.rrd", "expected a folder"),
                                ("--out-bag", tmp_path, "exists"), ("--out-bag", not_a_folder / "bag", "expected a folder"),
                                ("--save-particles", "-1", "expected a whole number")):
        code = main([*common, option, str(value)])
        err = capsys.readouterr().err
        assert code == 2, err
        assert option in err and said in err, err
        assert not out.exists(), f"{option} {value}: refused after the run folder was made"
    assert taken.read_text() == "a user's file"


def test_map_build_counts_the_frames_it_used(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    import shutil

    seq = tmp_path / "half"
    shutil.copytree(files["seq"], seq)
    gt = read_tum(seq / "groundtruth.txt")
    write_tum(seq / "groundtruth.txt", Trajectory(gt.timestamps[: N // 2], gt.poses[: N // 2]))
    out = run_ok(capsys, "map", "build", str(seq), "--depth-scale", "1000", "-o", str(tmp_path / "m.ply"), "-q")
    assert f"from {N // 2} frames of {seq} (of {N}: the others have no ground truth)" in out


def test_an_option_that_would_do_nothing_is_refused(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """Each of these ran as if the option were not there."""
    seq, gt = files["seq"], str(files["seq"] / "groundtruth.txt")
    run = ["localize", str(seq), "--map", str(files["map"]), "--depth-scale", "1000", "--odometry", gt,
           "--out", str(tmp_path / "runs"), "-q"]
    assert "threads: 2 with strategy serial, which runs on one thread" in bad(capsys, *run, "--threads", "2")
    assert "--init-sigma: the spread about --init" in bad(capsys, *run, "--global", "--init-sigma", "0.1 0.1 0.1")
    assert "--out-bag-storage: the storage of --out-bag's bag" in bad(capsys, *run, "--out-bag-storage", "mcap")
    demo = ["demo", "--quick", "--out", str(tmp_path / "demo")]
    assert "--kidnap-to: where --kidnap puts the robot down" in bad(capsys, *demo, "--kidnap-to", "kitchen")
    assert "--recovery-particles: the particles of a recovery" in bad(
        capsys, *demo, "--kidnap", "--no-recovery", "--recovery-particles", "900")
    assert not (tmp_path / "runs").exists() and not (tmp_path / "demo").exists()


def test_a_closed_stdout_ends_the_run_failed_not_without_a_summary(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import io
    import json

    class ClosedPipe(io.StringIO):  # `rgbd-mcl localize ... | head -c 1`
        def write(self, text: str) -> int:
            if "->" in text:
                raise BrokenPipeError(32, "Broken pipe")
            return len(text)

    gt = str(files["seq"] / "groundtruth.txt")
    monkeypatch.setattr("sys.stdout", ClosedPipe())
    code = main(["localize", str(files["seq"]), "--map", str(files["map"]), "--depth-scale", "1000", "--odometry",
                 gt, "--state", "6dof", "--out", str(tmp_path / "runs"), "-q"])
    assert code == 2 and "Broken pipe" in capsys.readouterr().err
    (run,) = sorted((tmp_path / "runs").glob("2*"))  # made, then left without a summary
    assert json.loads((run / "summary.json").read_text())["status"] == "failed"


def test_map_build_takes_a_dataset_or_the_simulator_not_both(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # it mapped the simulated apartment and dropped the dataset without a word
    line = bad(capsys, "map", "build", str(files["seq"]), "--sim", "-o", str(tmp_path / "m.ply"))
    assert f"{files['seq']} and --sim: expected a DATASET or --sim" in line
    assert not (tmp_path / "m.ply").exists()


def test_eval_says_when_delta_leaves_no_pose_pair(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    gt = str(files["seq"] / "groundtruth.txt")
    out = run_ok(capsys, "eval", gt, gt, "--delta", "1000")  # the RPE line was missing, nothing said why
    assert "ATE" in out and "RPE  none: --delta 1000 needs more than 1000 matched poses" in out


def test_no_command_overwrites_a_users_file(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    seq, gt = files["seq"], str(files["seq"] / "groundtruth.txt")
    mine = tmp_path / "mine.ply"
    for argv in (["map", "build", str(seq), "--depth-scale", "1000", "-o", str(mine)],
                 ["odometry", "simulate", gt, "-o", str(mine)],
                 ["eval", gt, gt, "--json", str(mine)],
                 ["localize", str(seq), "--map", str(files["map"]), "--depth-scale", "1000", "--odometry", gt,
                  "--out", str(tmp_path / "runs"), "--json", str(mine), "-q"]):
        mine.write_text("a user's file")
        assert f"{mine}: exists; give a new name" in bad(capsys, *argv), argv
        assert mine.read_text() == "a user's file", argv


def test_a_trajectory_whose_steps_overflow_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The file is refused at its first absurd line; a Trajectory built in code whose steps overflow the
    simulated noise, by simulate_odometry."""
    huge = tmp_path / "huge.txt"
    huge.write_text("1.0 1e300 0 0 0 0 0 1\n2.0 -1e300 0 0 0 0 0 1\n")
    assert "huge.txt:1: a position 1e+300 m from the origin" in bad(capsys, "odometry", "simulate", str(huge), "-o",
                                                                     str(tmp_path / "o.txt"))
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[:, 0, 3] = [1e300, -1e300]
    with pytest.raises(DatasetError, match="steps of up to 2e\\+300 m overflow"):
        simulate_odometry(Trajectory(np.array([1.0, 2.0]), poses))


def test_a_first_runs_rate_says_it_includes_compiling(
    files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """On a cold compile cache the run's frames/s is mostly the compilation (0.9 frames/s for 30 frames of
    a sim export that runs at 40): the result line says so, and only then."""
    import rgbd_mcl._cache

    seq = files["seq"]
    argv = ["localize", str(seq), "--map", str(files["map"]), "--odometry", str(seq / "groundtruth.txt"),
            "--depth-scale", "1000", "--state", "6dof", "--particles", "50", "--points", "100", "--no-plots", "-q"]
    monkeypatch.setattr(rgbd_mcl._cache, "kernels_compiled", lambda: False)
    cold = run_ok(capsys, *argv, "--out", str(tmp_path / "a"))
    monkeypatch.setattr(rgbd_mcl._cache, "kernels_compiled", lambda: True)
    warm = run_ok(capsys, *argv, "--out", str(tmp_path / "b"))
    assert "localize: compiling kernels" in cold and "(and this first run's compiling of the kernels)" in cold
    assert "compiling" not in warm and "frames/s decoding included" in warm


def test_global_needs_to_know_where_the_camera_sits(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """--global spreads a ground robot's base, level, over the floor; with no mount the camera is that
    base: on SUN3D's hand-held camera (1 m up, pitched 13-26 degrees down) the search then looked from
    the floor and ended 174 cm off, exit 0. Refused before any run folder; an explicit mount is taken."""
    seq, gt = files["seq"], str(files["seq"] / "groundtruth.txt")
    run = ["localize", str(seq), "--map", str(files["map"]), "--depth-scale", "1000", "--odometry", gt,
           "--state", "6dof", "--global", "--particles", "50", "--max-particles", "200", "--points", "100",
           "--no-plots", "-q"]
    err = bad(capsys, *run, "--out", str(tmp_path / "runs"))
    assert "--global: spreads a ground robot's base level over the map's floor" in err and "--base-to-camera" in err
    assert not (tmp_path / "runs").exists()
    run_ok(capsys, *run, "--base-to-camera", "0 0 0 0 0 0 1", "--out", str(tmp_path / "given"))


def test_a_full_disk_while_drawing_leaves_the_run_done_and_no_half_image(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The disk filled while the figures were drawn (a 600 kB tmpfs): the run was done and whole, yet the
    command ended "error: No space left on device" (exit 2), naming no file, without its result line."""
    import errno

    from matplotlib.figure import Figure

    def full_disk(self: Figure, fname: Path, **kwargs: object) -> None:
        Path(fname).write_bytes(b"\x89PNG half")  # what a write cut short leaves
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Figure, "savefig", full_disk)
    seq = files["seq"]
    code = main(["localize", str(seq), "--map", str(files["map"]), "--odometry", str(seq / "groundtruth.txt"),
                 "--depth-scale", "1000", "--state", "6dof", "--particles", "50", "--points", "100", "--out",
                 str(tmp_path / "r"), "-q"])
    out, err = capsys.readouterr()
    (run,) = sorted((tmp_path / "r").glob("2*"))
    assert code == 0 and "ATE RMSE" in out, err
    assert f"figures were not written ({run / 'topdown.png'}: No space left on device)" in err
    assert f"`rgbd-mcl plot {run}` draws them" in err and len(err.strip().splitlines()) == 1
    assert json.loads((run / "summary.json").read_text())["status"] == "done"
    assert not [p.name for p in run.iterdir() if p.suffix == ".png" or p.name.startswith(".")]


def test_the_result_line_counts_one_frame_as_one() -> None:
    from rgbd_mcl.cli.localize import result_line

    summary = {"iteration_ms_median": 15.0, "frames_per_s": 50.0, "predict_only_frames": 1, "widened_frames": 2}
    line = result_line(summary, 142, "camera")  # said "1 frames predicted only"
    assert line.endswith("; 1 frame predicted only; 2 frames with widened motion noise (odometry disagreed)")
    line = result_line({**summary, "sideways_frames": 1}, 142, "camera")
    assert line.endswith("2 frames with widened motion noise (odometry disagreed), 1 of them sideways")
