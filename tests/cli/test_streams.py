"""A stream whose reader left: what is written after is dropped, not raised."""

from __future__ import annotations

import io
import os

import pytest

from rgbd_mcl.cli.streams import ReaderMayLeave


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="reads where a descriptor points from /proc")
def test_writes_after_the_reader_left_are_dropped_and_go_to_dev_null() -> None:
    read_end, write_end = os.pipe()
    raw = io.TextIOWrapper(io.FileIO(write_end, "w"), line_buffering=True)
    stream = ReaderMayLeave(raw)
    stream.write("seen\n")
    assert os.read(read_end, 100) == b"seen\n"
    os.close(read_end)  # the reader leaves: `| head -1`
    with pytest.raises(BrokenPipeError):  # what the bare stream does, and what ended runs
        raw.write("lost\n")
    assert stream.write("dropped\n") == len("dropped\n")
    stream.flush()
    assert os.readlink(f"/proc/self/fd/{write_end}") == os.devnull
    stream.write("and the rest\n")
    assert stream.fileno() == write_end  # every other attribute is the stream's
    raw.close()


def test_a_reader_that_cannot_take_utf8_gets_escapes_not_an_error(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """PYTHONIOENCODING=ascii (or a C locale Python cannot coerce) and a folder named données: the first
    line a command printed with that name was an internal error (UnicodeEncodeError), a run marked failed."""
    import subprocess
    import sys

    folder = tmp_path / "données"
    folder.mkdir()
    (folder / "gt.txt").write_text("".join(f"{0.1 * i:.1f} {0.05 * i} 0 0 0 0 0 1\n" for i in range(5)))
    done = subprocess.run([sys.executable, "-m", "rgbd_mcl", "odometry", "simulate", str(folder / "gt.txt"), "-o",
                           str(folder / "odom.txt")], capture_output=True, env={**os.environ, "PYTHONIOENCODING": "ascii"},
                          check=False, timeout=120)
    assert done.returncode == 0, done.stderr
    assert b"donn\\xe9es" in done.stdout and (folder / "odom.txt").is_file()


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_disk_under_stdout_is_said_once_and_the_rest_dropped() -> None:
    """`rgbd-mcl localize ... > /dev/full` ended 'error: No space left on device' before its run folder."""
    told: list[str] = []
    raw = open("/dev/full", "w", buffering=1)  # noqa: SIM115 - closed below
    stream = ReaderMayLeave(raw, told.append)
    stream.write("localize: rec, 142 frames\n")
    stream.write("ATE RMSE 0.3 cm\n")
    stream.flush()
    assert told == ["No space left on device"]
    raw.close()


def test_a_librarys_long_warning_is_one_line(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """numba's warning on an environment variable it cannot parse (NUMBA_OPT=zz) printed its traceback."""
    import subprocess
    import sys

    (tmp_path / "a.txt").write_text("".join(f"{i}.0 {0.1 * i} 0 0 0 0 0 1\n" for i in range(5)))
    done = subprocess.run([sys.executable, "-m", "rgbd_mcl", "eval", str(tmp_path / "a.txt"), str(tmp_path / "a.txt")],
                          capture_output=True, text=True, env={**os.environ, "NUMBA_OPT": "zz"}, check=False, timeout=120)
    assert done.returncode == 0, done.stderr
    said = "rgbd-mcl: warning: Environment variable 'NUMBA_OPT' is defined but its associated value 'zz' could not be parsed."
    assert done.stderr.splitlines() == [said], done.stderr
