"""The command line under attack (issue 12): every hostile option, config, path and file is refused up
front with one line naming what is wrong (exit 2), before any work; nothing hangs, nothing a user wrote
is replaced. In-process through rgbd_mcl.cli.main for speed; the cases that could block or blow up
memory run in a forked child with a time and address-space limit (tests/cli/_child.py)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from rgbd_mcl.cli import main
from tests.cli._child import run_forked

COMMANDS = ["demo", "localize", "map build", "eval", "odometry simulate", "bench threads", "bench realtime"]


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    """Placeholders that exist (the checks before the run only look at what they are) and hostile ones."""
    afile = tmp_path / "afile"
    afile.write_text("x\n")
    (tmp_path / "dir").mkdir()
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    seq = tmp_path / "seq"
    seq.mkdir()
    gt = tmp_path / "gt.txt"
    gt.write_text("".join(f"{t}.0 {t * 0.1} 0 0 0 0 0 1\n" for t in range(1, 6)))
    (tmp_path / "map.ply").write_text("ply\n")
    return {"tmp": tmp_path, "afile": afile, "dir": tmp_path / "dir", "fifo": fifo, "seq": seq, "gt": gt,
            "map": tmp_path / "map.ply"}


def one_error(capsys: pytest.CaptureFixture[str], argv: list[str], *expected: str) -> str:
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2, (code, out, err)
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    error_lines = [ln for ln in lines if ": error:" in ln]
    assert len(error_lines) == 1, err
    for text in expected:
        assert text in error_lines[0], (text, error_lines[0])
    return error_lines[0]


def localize(f: dict[str, Path], *extra: str) -> list[str]:
    return ["localize", str(f["seq"]), "--map", str(f["map"]), "--out", str(f["tmp"] / "runs"), *extra]


# ---------------------------------------------------------------------------------- 3: option values

OPTION_CASES = [
    ("localize", ["--seed", "-1"], "--seed"),
    ("localize", ["--particles", "1000000000"], "--particles"),
    ("localize", ["--particles", "4.5"], "--particles"),
    ("localize", ["--threads", "0"], "--threads"),
    ("localize", ["--strategy", "create-join", "--threads", "100000"], "--threads"),
    ("localize", ["--max-depth", "nan"], "--max-depth"),
    ("localize", ["--max-depth", "-1"], "--max-depth"),
    ("localize", ["--max-depth", "0.01"], "--max-depth"),  # every frame only predicted, exit 0
    ("calibrate", ["GT", "--map", "GT", "-o", "OUT", "--max-depth", "0.05"], "--max-depth"),
    ("localize", ["--points", "0"], "--points"),
    ("localize", ["--depth-scale", "0"], "--depth-scale"),
    ("localize", ["--depth-scale", "1e-300"], "--depth-scale"),  # every depth infinite: a map of nothing
    ("map build", ["GT", "-o", "OUTPLY", "--depth-scale", "0.5"], "--depth-scale"),
    ("demo", ["--seed", "-1"], "--seed"),
    ("demo", ["--iterations", "0"], "--iterations"),
    ("demo", ["--kidnap=-7"], "--kidnap"),
    ("demo", ["--voxel", "0"], "--voxel"),
    ("demo", ["--particles", "abc"], "--particles"),
    ("bench realtime", ["--frames", "0"], "--frames"),
    ("bench realtime", ["--threads", "100000"], "--threads"),
    ("bench threads", ["--threads", "100000"], "--threads"),
    ("bench threads", ["--particles", "2"], "--particles"),
    ("odometry simulate", ["GT", "-o", "OUT", "--seed", "-1"], "--seed"),
    ("odometry simulate", ["GT", "-o", "OUT", "--scale-translation", "1e308"], "--scale-translation"),
    ("odometry simulate", ["GT", "-o", "OUT", "--noise-scale", "nan"], "--noise-scale"),
    ("eval", ["GT", "GT", "--max-dt", "0"], "--max-dt"),
    ("eval", ["GT", "GT", "--delta", "0"], "--delta"),
    ("map build", ["-o", "OUT", "--voxel", "-1"], "--voxel"),
    ("map build", ["-o", "OUT", "--stride", "0"], "--stride"),
    # a fresh hostile set (issue 23): values the parsers took before, each ending in garbage or a stall
    ("localize", ["--depth-scale", "1e300"], "--depth-scale"),  # every reading below a micrometre
    ("demo", ["--voxel", "0.002"], "--voxel"),  # the rendered map's voxels mostly hit once: 27 cm ATE
    ("map build", ["--sim", "-o", "OUTPLY", "--voxel", "0.002"], "--voxel"),
    ("sim building", ["-o", "OUTPLY", "--voxel", "0.0001"], "--voxel"),  # 31 points and 1.8 GB
    ("map convert", ["GT", "-o", "OUTPLY", "--voxel", "1e-300"], "--voxel"),  # int64 overflow: 1 point
    ("bench threads", ["--strategies", ","], "--strategies"),  # ran every strategy for minutes
    ("bench threads", ["--strategies", "pool,fast"], "--strategies"),
    ("bench threads", ["--rate", "1e12"], "--rate"),
    ("bench realtime", ["--rate", "30,1e12"], "--rate"),
    ("bench threads", ["--plot", "OUT"], "--plot"),  # matplotlib refused .txt after the whole run
    ("ros2 play", ["GT", "--discovery-wait", "nan"], "--discovery-wait"),  # internal errors, exit 1
    ("ros2 play", ["GT", "--rate", "1e-300"], "--rate"),
    ("ros2 play", ["GT", "--frames", "0"], "--frames"),  # "0 frames published", exit 0
    ("ros2 play", ["GT", "--loops", "0"], "--loops"),
    ("ros2", ["--duration", "nan"], "--duration"),
    ("eval", ["GT", "GT", "--max-dt", "1e300"], "--max-dt"),  # paired every pose with the nearest, however far
    ("demo", ["--points", "10000000"], "--points"),  # the simulator traced 5 x 10^7 rays a frame: minutes each
    ("bench threads", ["--points", "200000"], "--points"),
    ("bench threads", ["--warmup", "1000000"], "--warmup"),  # hours of untimed iterations
    ("calibrate", ["GT", "--map", "GT", "-o", "OUT", "--runs", "1000000"], "--runs"),
]


def test_folder_options_given_for_a_bag_are_refused_by_name(capsys: pytest.CaptureFixture[str], files: dict[str, Path]) -> None:
    # the bag's own loader refused them as "unknown option(s) groundtruth; it takes depth_topic, ..."
    bag = files["tmp"] / "bag2"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    argv = ["localize", str(bag), "--map", str(files["map"]), "--out", str(files["tmp"] / "runs"),
            "--groundtruth", str(files["gt"]), "--depth-scale", "1000"]
    one_error(capsys, argv, "--depth-scale, --groundtruth: for TUM folders only", "is a rosbag dataset")


@pytest.mark.parametrize(("command", "extra", "option"), OPTION_CASES,
                         ids=[f"{c}{' '.join(e)}" for c, e, _ in OPTION_CASES])
def test_bad_option_values_are_refused_by_name(
    capsys: pytest.CaptureFixture[str], files: dict[str, Path], command: str, extra: list[str], option: str
) -> None:
    swap = {"GT": str(files["gt"]), "OUT": str(files["tmp"] / "o.txt"), "OUTPLY": str(files["tmp"] / "o.ply")}
    extra = [swap.get(e, e) for e in extra]
    argv = localize(files, *extra) if command == "localize" else [*command.split(), *extra]
    one_error(capsys, argv, option)
    assert not any((files["tmp"] / name).exists() for name in ("runs", "o.txt", "o.ply"))


FILTER_CASES = [
    (["--init-sigma", "abc"], "--init-sigma"),
    (["--init-sigma", "0.1 0.1"], "--init-sigma"),
    (["--motion", "trans_per_m=abc"], "motion.trans_per_m"),
    (["--motion", "trans_per_m=-1"], "motion.trans_per_m"),
    (["--motion", "rot_floor=nan"], "motion.rot_floor"),
    (["--sensor", "radius=abc"], "sensor.radius"),
    (["--sensor", "sigma_color=0"], "sensor.sigma_color"),
    (["--sensor", "use_color=maybe"], "sensor.use_color"),
    (["--sensor", "radius=1e9"], "sensor.radius"),
    (["--sensor", "bogus=1"], "bogus"),
    (["--init-sigma", "1e9 1e9 1"], "--init-sigma"),  # ran to an ATE of 1e11 cm
    (["--motion", "trans_per_m=0.1,trans_per_m=0.2"], "trans_per_m given twice"),
    (["--sensor", ""], "--sensor"),
]


@pytest.mark.parametrize(("extra", "field"), FILTER_CASES, ids=[" ".join(e) for e, _ in FILTER_CASES])
def test_bad_filter_options_are_refused_before_any_input_is_read(
    capsys: pytest.CaptureFixture[str], files: dict[str, Path], extra: list[str], field: str
) -> None:
    # the map is a stub that would fail to parse: the error must be about the option, found first
    one_error(capsys, localize(files, *extra), field)


# --------------------------------------------------------------------------------------- 4: --config

CONFIG_CASES = [
    ({"config": None}, '"config" must be an object'),
    ({"config": [1, 2]}, '"config" must be an object'),
    ([1, 2], "expected a JSON object"),
    ({"regeneration_sigma": 5}, "regeneration_sigma"),
    ({"motion": "fast"}, "motion"),
    ({"seed": "x"}, "config.seed"),
    ({"particles": 4.5}, "config.particles"),
    ({"particles": 10**12}, "particles"),
    ({"sensor": {"radius": None}}, "sensor.radius"),
    ({"sensor": {"radius": "abc"}}, "sensor.radius"),
    ({"sensor": {"use_color": "maybe"}}, "sensor.use_color"),
    ({"config": {"motion": {"trans_per_m": -0.5}}}, "motion.trans_per_m"),
    ({"unknown": 1}, "unknown"),
]


@pytest.mark.parametrize(("content", "field"), CONFIG_CASES, ids=[json.dumps(c) for c, _ in CONFIG_CASES])
def test_config_files_of_the_wrong_shape(
    capsys: pytest.CaptureFixture[str], files: dict[str, Path], content: object, field: str
) -> None:
    config = files["tmp"] / "config.json"
    config.write_text(json.dumps(content))
    one_error(capsys, localize(files, "--config", str(config)), "--config" if "JSON" in field or "config\"" in field
              else field)


def test_config_that_is_not_json_names_the_file(capsys: pytest.CaptureFixture[str], files: dict[str, Path]) -> None:
    one_error(capsys, localize(files, "--config", str(files["afile"])), "--config", str(files["afile"]))


# ----------------------------------------------------------------------------- 1: output paths, early


def output_cases(f: dict[str, Path]) -> list[tuple[list[str], str]]:
    a, d = str(f["afile"]), str(f["dir"])
    return [
        (localize(f)[:-2] + ["--out", a], "--out"),
        (localize(f)[:-2] + ["--out", "/dev/null/x"], "--out"),
        (localize(f)[:-2] + ["--out", "/proc/x"], "--out"),
        (localize(f, "--json", d), "--json"),
        (localize(f, "--json", "/proc/nope/s.json"), "--json"),
        (["map", "build", str(f["seq"]), "-o", a + "/m.ply"], "--output"),
        (["map", "build", "--sim", "-o", d], "--output"),
        (["demo", "--out", a], "--out"),
        (["demo", "--json", d], "--json"),
        (["bench", "threads", "--out", a], "--out"),
        (["bench", "realtime", "--out", "/dev/null/x"], "--out"),
        (["bench", "realtime", "--out", str(f["tmp"] / "b"), "--json", d], "--json"),
        (["odometry", "simulate", str(f["gt"]), "-o", a + "/x"], "--output"),
        (["eval", str(f["gt"]), str(f["gt"]), "--json", d], "--json"),
        (["calibrate", str(f["seq"]), "--map", str(f["map"]), "-o", str(f["tmp"] / "c.txt")], "--output"),
        (["plot", d, "--out", a], "--out"),
        (["ros2", "--stats", a], "--stats"),  # the node wrote its statistics over it on exit
    ]


@pytest.mark.parametrize("case", range(17))
def test_unwritable_outputs_are_refused_before_the_run(
    capsys: pytest.CaptureFixture[str], files: dict[str, Path], case: int
) -> None:
    argv, option = output_cases(files)[case]
    before = sorted(p.name for p in files["tmp"].iterdir())
    one_error(capsys, argv, option)
    assert sorted(p.name for p in files["tmp"].iterdir()) == before  # nothing made, nothing replaced
    assert files["afile"].read_text() == "x\n"


# -------------------------------------------------------------------------------- 5: input paths

INPUT_CASES = [
    ("--map", "dir", "map"), ("--map", "fifo", "map"), ("--odometry", "fifo", "--odometry"),
    ("--odometry", "/dev/zero", "--odometry"), ("--config", "/dev/zero", "--config"),
    ("--config", "fifo", "--config"), ("--groundtruth", "dir", "--groundtruth"),
]


@pytest.mark.parametrize(("option", "which", "named"), INPUT_CASES, ids=[f"{o} {w}" for o, w, _ in INPUT_CASES])
def test_inputs_must_be_regular_files(files: dict[str, Path], option: str, which: str, named: str) -> None:
    path = files.get(which, Path(which))
    argv = localize(files)
    if option == "--map":
        argv[argv.index("--map") + 1] = str(path)
    else:
        argv += [option, str(path)]
    result = run_forked(argv, seconds=20)
    assert result.code == 2 and "Traceback" not in result.err, result
    assert named in result.err and str(path) in result.err, result.err


@pytest.mark.parametrize("argv", [["eval", "FIFO", "GT"], ["odometry", "simulate", "/dev/zero", "-o", "OUT"],
                                  ["eval", "GT", "/dev/zero"], ["odometry", "simulate", "DIR", "-o", "OUT"]])
def test_trajectory_inputs_never_block_or_read_forever(files: dict[str, Path], argv: list[str]) -> None:
    swap = {"FIFO": str(files["fifo"]), "GT": str(files["gt"]), "OUT": str(files["tmp"] / "o.txt"),
            "DIR": str(files["dir"])}
    result = run_forked([swap.get(a, a) for a in argv], seconds=20)
    assert result.code == 2 and "Traceback" not in result.err, result


@pytest.mark.parametrize(("argv", "named"), [
    # the bag folder came first, then the JSON failed on it after the run, naming a temporary file
    (["localize", "SEQ", "--map", "MAP", "--out", "RUNS", "--json", "SAME", "--out-bag", "SAME"], "--json and --out-bag"),
    # the figure was written over the JSON
    (["bench", "threads", "--out", "RUNS", "--json", "SAME", "--plot", "SAME"], "--json and --plot"),
])
def test_two_outputs_of_one_path_are_refused_before_the_run(capsys: pytest.CaptureFixture[str], files: dict[str, Path],
                                                            argv: list[str], named: str) -> None:
    swap = {"SEQ": str(files["seq"]), "MAP": str(files["map"]), "RUNS": str(files["tmp"] / "runs"),
            "SAME": str(files["tmp"] / "same.png")}
    one_error(capsys, [swap.get(a, a) for a in argv], named, "expected a file of its own for each")
    assert not (files["tmp"] / "runs").exists() and not (files["tmp"] / "same.png").exists()


@pytest.mark.parametrize(("argv", "option"), [
    (["eval", "GT", "GT", "--json", "newdir/"], "--json"),  # Path dropped the slash: a file named newdir
    (["odometry", "simulate", "GT", "-o", "newdir/"], "-o/--output"),
    (["localize", "SEQ", "--map", "GT", "--out", ""], "--out"),  # Path('') is the working folder
    (["localize", "SEQ", "--map", "", "--out", "RUNS"], "--map"),
])
def test_an_empty_path_or_a_folders_for_a_file_is_refused(capsys: pytest.CaptureFixture[str], files: dict[str, Path],
                                                          argv: list[str], option: str) -> None:
    swap = {"GT": str(files["gt"]), "SEQ": str(files["seq"]), "RUNS": str(files["tmp"] / "runs")}
    one_error(capsys, [swap.get(a, a) for a in argv], f"argument {option}")
    assert not (files["tmp"] / "newdir").exists() and not (files["tmp"] / "runs").exists()


def test_a_mount_file_that_is_a_folder_says_so(files: dict[str, Path]) -> None:
    # it said "(no such file either)" of a folder, a FIFO or /dev/zero
    from rgbd_mcl.errors import ConfigError
    from rgbd_mcl.frames import transform_from_text

    for path in (files["dir"], files["fifo"], Path("/dev/zero")):
        with pytest.raises(ConfigError, match=r"--base-to-camera: cannot read .* \(not a regular file: a folder"):
            transform_from_text(str(path))
