"""The one boundary in rgbd_mcl.cli.main, for every subcommand: bad input is one line and exit 2, an
interrupt exit 130, an OS error one line naming the file, anything else exit 1 with where to report it
(the traceback only with --debug). Each subcommand's run function is replaced by one that raises."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import rgbd_mcl.cli.bench
import rgbd_mcl.cli.demo
import rgbd_mcl.cli.eval
import rgbd_mcl.cli.localize
import rgbd_mcl.cli.map
import rgbd_mcl.cli.odometry
import rgbd_mcl.cli.sim
from rgbd_mcl.cli import REPORT_TO, main
from rgbd_mcl.errors import ConfigError

#: subcommand -> (module, run function's name, arguments that parse)
SUBCOMMANDS = {
    "demo": (rgbd_mcl.cli.demo, "run_demo", ["demo"]),
    "localize": (rgbd_mcl.cli.localize, "run_localize", ["localize", "d", "--map", "m.ply", "--out", "o"]),
    "map build": (rgbd_mcl.cli.map, "run_build", ["map", "build", "--sim", "-o", "m.ply"]),
    "map convert": (rgbd_mcl.cli.map, "run_convert", ["map", "convert", "scan.laz", "-o", "m.ply"]),
    "sim building": (rgbd_mcl.cli.sim, "run_building", ["sim", "building", "-o", "b.ply"]),
    "eval": (rgbd_mcl.cli.eval, "run_eval", ["eval", "a.txt", "b.txt"]),
    "odometry simulate": (rgbd_mcl.cli.odometry, "run_simulate", ["odometry", "simulate", "g.txt", "-o", "o.txt"]),
    "bench threads": (rgbd_mcl.cli.bench, "run_threads", ["bench", "threads"]),
    "bench realtime": (rgbd_mcl.cli.bench, "run_realtime_bench", ["bench", "realtime"]),
}

FAULTS = {
    "bad input": (ConfigError("--x: expected a number,\nfound 'abc'"), 2, "rgbd-mcl: error: --x: expected a number, found 'abc'"),
    "interrupt": (KeyboardInterrupt(), 130, "rgbd-mcl: interrupted"),
    "os error": (PermissionError(13, "Permission denied", "/some/file"), 2, "rgbd-mcl: error: /some/file: Permission denied"),
    "out of memory": (MemoryError(), 2, "rgbd-mcl: error: out of memory"),
    "internal": (ZeroDivisionError("float division by zero"), 1, "rgbd-mcl: internal error: ZeroDivisionError"),
}


@pytest.mark.parametrize("fault", FAULTS)
@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_every_subcommand_turns_every_fault_into_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], command: str, fault: str
) -> None:
    module, name, argv = SUBCOMMANDS[command]
    error, code, line = FAULTS[fault]

    def raising(args: argparse.Namespace) -> int:
        raise error

    monkeypatch.setattr(module, name, raising)
    assert main(argv) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.splitlines()[0] == line or err.splitlines()[0].startswith(line), err
    if code == 1:
        assert REPORT_TO in err and "--debug" in err
    else:
        assert len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_debug_shows_the_traceback_of_an_internal_error(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    module, name, argv = SUBCOMMANDS[command]
    monkeypatch.setattr(module, name, lambda args: 1 / 0)
    assert main(["--debug", *argv]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError" in err and REPORT_TO in err


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_usage_errors_exit_2_in_one_line(capsys: pytest.CaptureFixture[str], command: str) -> None:
    """argparse printed its usage block first: two dozen lines before the message for localize."""
    assert main([*command.split(), "--no-such-option"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert ": error: " in err and err.rstrip().endswith("--help)"), err


def test_main_gives_the_callers_signal_handlers_back(monkeypatch: pytest.MonkeyPatch) -> None:
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    monkeypatch.setattr(rgbd_mcl.cli.eval, "run_eval", lambda args: 0)
    assert main(["eval", "a", "b"]) == 0
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


# ------------------------------------------------------------------------ 9: signals at any moment


def _command(tmp_path: Path) -> list[str]:
    exe = Path(sys.executable).with_name("rgbd-mcl")
    return [str(exe), "demo", "--quick", "--out", str(tmp_path / "runs")]


# The first signal goes out once the package has started importing (it makes its numba cache folder right
# after installing the start-up handlers): from that moment on, any interrupt must end in 130. Before it,
# the interpreter is still importing its own site module, where no package code can run.
@pytest.mark.parametrize("delays", [(0.0,), (0.1,), (0.5,), (1.5,), (1.5, 0.05)],
                         ids=["at-import", "0.1s", "0.5s", "1.5s", "double"])
def test_an_interrupt_at_start_up_or_twice_exits_130_without_a_traceback(tmp_path: Path, delays: tuple[float, ...]) -> None:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["RGBD_MCL_CACHE"] = str(tmp_path / "cache")
    proc = subprocess.Popen(_command(tmp_path), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=env)
    deadline = time.monotonic() + 60
    while not (tmp_path / "cache" / "numba").exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.002)
    for delay in delays:
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err


@pytest.mark.parametrize("command", ["odometry simulate", "map convert", "eval --json"])
def test_an_output_that_appears_while_the_command_runs_is_not_overwritten(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Checked new at the start, the output name is taken before the command writes (a second run of the
    same command, the user's copy): exit 2, the file left as it is, the result beside it."""
    import numpy as np

    import rgbd_mcl.map.io
    import rgbd_mcl.pipeline.results
    import rgbd_mcl.trajectory
    from rgbd_mcl.geometry import matrix_from_planar
    from rgbd_mcl.map.point_map import ColorPointMap
    from rgbd_mcl.trajectory import Trajectory

    gt, scan = tmp_path / "gt.txt", tmp_path / "scan.ply"
    rgbd_mcl.trajectory.write_tum(gt, Trajectory(0.1 * np.arange(20), matrix_from_planar(
        0.05 * np.arange(20), np.zeros(20), np.zeros(20))))
    rgbd_mcl.map.io.write_map(scan, ColorPointMap.from_rgb(np.random.default_rng(0).random((50, 3)),
                                                          np.full((50, 3), 0.5)))
    out = tmp_path / {"odometry simulate": "odom.txt", "map convert": "map.ply", "eval --json": "eval.json"}[command]
    module, name = {"odometry simulate": (rgbd_mcl.trajectory, "write_tum"), "map convert": (rgbd_mcl.map.io, "write_map"),
                    "eval --json": (rgbd_mcl.pipeline.results, "write_json")}[command]
    real = getattr(module, name)

    def users_file_first(path: Path, data: object) -> None:
        out.write_text("the user's\n")
        real(path, data)

    monkeypatch.setattr(module, name, users_file_first)
    argv = {"odometry simulate": ["odometry", "simulate", str(gt), "-o", str(out)],
            "map convert": ["map", "convert", str(scan), "-o", str(out)],
            "eval --json": ["eval", str(gt), str(gt), "--json", str(out)]}[command]
    assert main(argv) == 2
    kept = out.with_name(f"{out.stem}-2{out.suffix}")
    err = capsys.readouterr().err.strip()
    assert err == (f"rgbd-mcl: error: {out}: appeared while this ran; left as it is (nothing is overwritten), "
                   f"the result is in {kept}")
    assert out.read_text() == "the user's\n" and kept.stat().st_size > 0
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


@pytest.mark.parametrize("command", ["ros2 params config", "ros2 params -o", "calibrate --output"])
def test_a_name_a_yaml_output_would_hold_must_be_utf8(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A file name with bytes that are not UTF-8 went into calibrate's and ros2 params' YAML (a comment,
    the node's config parameter): writing it was an internal error that left a partial file behind."""
    odd = os.fsdecode(b"\xff")
    config = tmp_path / (f"c{odd}.yaml" if command == "ros2 params config" else "c.yaml")
    config.write_text("particles: 300\n")
    out = tmp_path / (f"p{odd}.yaml" if command != "ros2 params config" else "p.yaml")
    argv = (["ros2", "params", str(config), "-o", str(out)] if command.startswith("ros2") else
            ["calibrate", str(tmp_path), "--map", str(config), "-o", str(out)])
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    named = {"ros2 params config": "config", "ros2 params -o": "-o", "calibrate --output": "--output"}[command]
    assert err.startswith(f"rgbd-mcl: error: {named} ") and err.endswith(
        "a file name that is not UTF-8; the YAML this writes names it, and YAML is UTF-8: rename it"), err
    assert "\n" not in err and not out.exists()
