"""rgbd_mcl.cli.interrupts and the run folder's status: no signal is lost, whatever swallows its raise, and
a summary never stays "running"."""

from __future__ import annotations

import gc
import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from rgbd_mcl.cli import interrupts
from rgbd_mcl.cli.outputs import mark_done, run_status


@pytest.fixture
def command_handlers() -> object:
    """The command's handler on SIGINT and SIGTERM, as ``main`` installs it."""
    interrupts.reset()
    previous = {s: signal.signal(s, interrupts.interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, handler in previous.items():
        signal.signal(s, handler)
    interrupts.reset()


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    """A run folder inside its results root, where ``latest`` goes."""
    (tmp_path / "run").mkdir()
    return tmp_path / "run"


def signal_inside_a_destructor(signum: int) -> None:
    """The signal lands while Python runs a ``__del__``, which prints the handler's KeyboardInterrupt as
    "Exception ignored" and carries on: what numba's ctypes callbacks do under ``prange``."""

    class Swallows:
        def __del__(self) -> None:
            os.kill(os.getpid(), signum)
            time.sleep(0.05)  # the handler runs here

    Swallows()


#: What Python prints for the swallowed raise; the command's own hook keeps it quiet.
SWALLOWED = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")


@SWALLOWED
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_whose_raise_was_swallowed_still_interrupts(command_handlers: object, signum: int) -> None:
    signal_inside_a_destructor(signum)  # returns normally: the raise was swallowed
    with pytest.raises(KeyboardInterrupt):
        interrupts.check()


@SWALLOWED
def test_a_run_whose_signal_was_swallowed_ends_interrupted_not_done(command_handlers: object, run_dir: Path) -> None:
    summary: dict[str, object] = {"status": "running"}
    with pytest.raises(KeyboardInterrupt), run_status(run_dir, summary, []):
        signal_inside_a_destructor(signal.SIGTERM)
        mark_done(run_dir, summary, {"ate_rmse_m": 0.01}, None)
    assert json.loads((run_dir / "summary.json").read_text())["status"] == "interrupted"


def test_a_second_signal_while_the_status_is_written_does_not_cut_it_short(
    command_handlers: object, run_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rgbd_mcl.pipeline import results

    write_json = results.write_json

    def impatient_user(path: Path, data: object) -> None:
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C again, while the interrupted status is being written
        time.sleep(0.05)
        write_json(path, data)

    monkeypatch.setattr(results, "write_json", impatient_user)
    summary: dict[str, object] = {"status": "running"}
    with pytest.raises(KeyboardInterrupt), run_status(run_dir, summary, []):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)
    assert json.loads((run_dir / "summary.json").read_text())["status"] == "interrupted"


def test_any_error_ends_the_run_failed_with_its_message(run_dir: Path) -> None:
    summary: dict[str, object] = {"status": "running"}
    with pytest.raises(ZeroDivisionError), run_status(run_dir, summary, []):
        raise ZeroDivisionError("a defect\nin two lines")
    written = json.loads((run_dir / "summary.json").read_text())
    assert written["status"] == "failed" and written["error"] == "a defect in two lines"


def test_on_a_full_disk_the_run_still_ends_failed(run_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    from rgbd_mcl.pipeline import results

    (run_dir / "summary.json").write_text('{"status": "running"}')

    def no_room(path: Path, data: object) -> None:  # the atomic copy needs room a full disk has not
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(results, "write_json", no_room)
    summary: dict[str, object] = {"status": "running"}
    with pytest.raises(OSError), run_status(run_dir, summary, []):
        raise OSError(errno.ENOSPC, "No space left on device", str(run_dir / "particles.npz"))
    assert json.loads((run_dir / "summary.json").read_text())["status"] == "failed"  # it said "running" for good


def test_after_a_signal_a_finalizer_failing_on_a_half_built_object_is_quiet(
    command_handlers: object, capsys: pytest.CaptureFixture[str]
) -> None:
    """Found by CI: Ctrl-C inside ZipFile's constructor left an object whose ``__del__`` then raised
    AttributeError, printed as "Exception ignored ... Traceback" after "rgbd-mcl: interrupted"."""

    class HalfBuilt:
        def __del__(self) -> None:
            raise AttributeError("'HalfBuilt' object has no attribute '_writing'")

    def collect() -> None:
        HalfBuilt()
        gc.collect()

    previous = sys.unraisablehook
    sys.unraisablehook = interrupts.quiet_unraisable
    try:
        collect()  # no signal yet: a finalizer's error is a defect, and is printed
        assert "AttributeError" in capsys.readouterr().err
        with pytest.raises(KeyboardInterrupt):
            interrupts.interrupt(signal.SIGINT, None)  # the command's handler: the signal is recorded
        collect()
        assert capsys.readouterr().err == ""
    finally:
        sys.unraisablehook = previous
        interrupts.reset()


def test_a_run_without_a_signal_is_done(command_handlers: object, run_dir: Path) -> None:
    summary: dict[str, object] = {"status": "running"}
    with run_status(run_dir, summary, []):
        mark_done(run_dir, summary, {"ate_rmse_m": 0.01}, None)
    assert json.loads((run_dir / "summary.json").read_text()) == {"status": "done", "ate_rmse_m": 0.01}


def test_signals_wait_for_the_end_of_a_deferred_block(ctrl_c: object) -> None:
    reached = False
    with pytest.raises(KeyboardInterrupt), interrupts.signals_deferred():
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)  # the handler would run here, were it not deferred
        reached = True
    assert reached
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_what_fails_after_the_run_is_done_leaves_it_done(command_handlers: object, run_dir: Path) -> None:
    summary: dict[str, object] = {"status": "running"}
    with pytest.raises(RuntimeError), run_status(run_dir, summary, []):
        mark_done(run_dir, summary, {"ate_rmse_m": 0.01}, None)
        raise RuntimeError("the plots failed")
    assert json.loads((run_dir / "summary.json").read_text())["status"] == "done"


def test_sighup_is_handled_unless_nohup_ignores_it() -> None:
    from rgbd_mcl._startup import handled_signals

    before = signal.signal(signal.SIGHUP, signal.SIG_DFL)
    try:
        assert signal.SIGHUP in handled_signals()  # a closed terminal ends the run interrupted, not "running"
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        assert handled_signals() == (signal.SIGINT, signal.SIGTERM)  # `nohup rgbd-mcl ...` outlives the terminal
    finally:
        signal.signal(signal.SIGHUP, before)
