"""Nothing lost: ``rgbd-mcl demo`` stopped by SIGINT or SIGTERM in mid-run, as a real process.

The demo runs in a subprocess; once its trajectory holds a few poses the test sends the signal and
checks what an interrupted run promises: exit code 130, whole-line TUM files that read back, and a
valid summary.json saying "interrupted" with as many iterations as the files hold.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rgbd_mcl.sim.world import prepare_world
from rgbd_mcl.trajectory import read_tum

POSES_BEFORE_SIGNAL = 4
#: The wait for the first poses and for the exit, at least; a slow machine gets more (the ``timeout_s`` fixture).
MIN_TIMEOUT_S = 25.0


def demo_command(out: Path, cache_dir: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "rgbd_mcl", "demo", "--quick", "--out", str(out), "--cache-dir", str(cache_dir),
            *extra]


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A map cache holding the quick demo's map, so the subprocess starts localizing within seconds."""
    cache = tmp_path_factory.mktemp("cache")
    prepare_world(seed=0, quick=True, cache_dir=cache)
    return cache


@pytest.fixture(scope="module")
def timeout_s(cache_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> float:
    """Run the demo once to its end with a few iterations: it compiles (or loads) every kernel the
    interrupted runs need, and its duration sizes their time limit, so a cold or busy machine does not
    fail them."""
    out = tmp_path_factory.mktemp("warm")
    t0 = time.monotonic()
    done = subprocess.run(demo_command(out, cache_dir, "--iterations", str(POSES_BEFORE_SIGNAL + 1)),
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, timeout=900, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return max(MIN_TIMEOUT_S, 3.0 * (time.monotonic() - t0))


def pose_lines(path: Path) -> list[str]:
    if not path.exists():
        return []
    return [line for line in path.read_text().splitlines() if line and not line.startswith("#")]


def interrupted_demo(
    tmp_path: Path, cache_dir: Path, signum: int, timeout_s: float
) -> tuple[int, str, Path]:
    """Run the quick demo, signal it once the trajectory has a few poses; (exit code, stderr, run folder)."""
    out = tmp_path / "results"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cmd = demo_command(out, cache_dir)
    # a terminal's child gets SIGHUP's default action; a test runner started under nohup would pass on SIG_IGN
    hup = signal.signal(signal.SIGHUP, signal.SIG_DFL)
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    finally:
        signal.signal(signal.SIGHUP, hup)
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            runs = sorted(out.glob("2*"))
            if runs and len(pose_lines(runs[0] / "trajectory.txt")) >= POSES_BEFORE_SIGNAL:
                break
            time.sleep(0.05)
        assert proc.poll() is None, (
            "the demo ended before it could be interrupted: " + proc.stderr.read()[-2000:]
        )
        assert time.monotonic() < deadline, "the demo wrote no poses in time"
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    (run,) = sorted(out.glob("2*"))
    return proc.returncode, err, run


# SIGHUP: the terminal or the ssh session closed; it left the run "running" for good
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_interrupted_demo_keeps_complete_files_and_says_so(
    tmp_path: Path, cache_dir: Path, timeout_s: float, signum: int
) -> None:
    code, err, run = interrupted_demo(tmp_path, cache_dir, signum, timeout_s)
    assert code == 130, err[-2000:]
    assert "rgbd-mcl: interrupted" in err and "Traceback" not in err

    summary = json.loads((run / "summary.json").read_text())  # valid JSON, not half a file
    assert summary["status"] == "interrupted"
    n = summary["iterations"]
    assert n >= POSES_BEFORE_SIGNAL
    # Every file was closed on a whole line, and they agree with each other and with the summary.
    for name in ("trajectory.txt", "groundtruth.txt", "odometry.txt"):
        text = (run / name).read_text()
        assert text.endswith("\n"), name
        assert len(read_tum(run / name)) == n, name
    records = [json.loads(line) for line in (run / "iterations.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in records] == list(range(n))
    # the figures are those of the iterations that ran: the ATE of the files as written
    estimate, truth = read_tum(run / "trajectory.txt"), read_tum(run / "groundtruth.txt")
    planar = np.linalg.norm(estimate.poses[:, :2, 3] - truth.poses[:, :2, 3], axis=1)
    assert summary["ate_rmse_m"] == pytest.approx(float(np.sqrt(np.mean(planar**2))), abs=1e-5)
    assert not list(run.glob("*.tmp"))


def test_a_reader_of_stdout_gone_away_leaves_the_run_to_finish(tmp_path: Path, cache_dir: Path,
                                                               timeout_s: float) -> None:
    """`rgbd-mcl demo | head -c 1`: the reader leaves before the first line, the run goes on to its end,
    its files whole and its exit status its own, with no word about the pipe (tests/cli/test_streams.py:
    stderr's the same)."""
    out = tmp_path / "results"
    proc = subprocess.Popen(demo_command(out, cache_dir, "--iterations", "3"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    assert proc.stdout is not None
    proc.stdout.close()
    _, said = proc.communicate(timeout=timeout_s)
    assert proc.returncode == 0, said[-2000:]
    assert b"pipe" not in said.lower() and b"Traceback" not in said, said[-2000:]
    (run,) = sorted(out.glob("2*"))
    assert json.loads((run / "summary.json").read_text())["status"] == "done"
    assert len(pose_lines(run / "trajectory.txt")) == 3


def test_an_interrupt_that_lands_inside_a_compiled_call_still_ends_as_an_interrupt(
    tmp_path: Path, cache_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The handler's KeyboardInterrupt raised while numba's dispatcher returns from a kernel comes out as
    "SystemError: CPUDispatcher(...) returned a result with an exception set", caused by it (seen once in
    CI, SIGTERM during the resampling): the run still ends as interrupted, not as an internal error."""
    from rgbd_mcl.cli import main
    from rgbd_mcl.mcl.filter import ParticleFilter

    resample, calls = ParticleFilter.resample, [0]

    def resample_then_signalled(self, *args, **kwargs):  # the fifth resampling is "interrupted"
        calls[0] += 1
        if calls[0] == 5:
            try:
                raise KeyboardInterrupt("signal 15")
            except KeyboardInterrupt as signalled:
                raise SystemError("CPUDispatcher(<function systematic_gather>) returned a result with an "
                                  "exception set") from signalled
        return resample(self, *args, **kwargs)

    monkeypatch.setattr(ParticleFilter, "resample", resample_then_signalled)
    out = tmp_path / "results"
    code = main(demo_command(out, cache_dir, "--no-plots")[3:])
    err = capsys.readouterr().err
    assert code == 130 and "rgbd-mcl: interrupted" in err and "internal error" not in err, err
    (run,) = sorted(out.glob("2*"))
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["iterations"] == 4
