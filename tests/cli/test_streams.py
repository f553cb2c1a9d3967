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
