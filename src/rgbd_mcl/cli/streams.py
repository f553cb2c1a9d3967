"""Standard output and error as the command leaves them to whoever reads: the command's work is its
files, so what becomes of its printed lines must not end a run that is half done.

- A reader may close them (``rgbd-mcl localize ... | head``, a pager quit, a log viewer stopped), or
  the disk under ``> run.log`` fill: the first failed write on a stream points its file descriptor at
  /dev/null; what the command prints from then on, and the interpreter's last flush, go nowhere, and
  the run goes on to its status and exit code as if the reader had stayed (a full disk under stdout
  is said on stderr).
- A reader may not take UTF-8 (``PYTHONIOENCODING=ascii``, a C locale Python cannot coerce): a
  character its encoding lacks (a folder named ``données``) is written as a backslash escape, as
  stderr does by default, not raised.
"""

from __future__ import annotations

import io
import os
import sys
from collections.abc import Callable
from typing import Any, TextIO


class ReaderMayLeave:
    """A text stream whose reader may go away: a write or flush that fails (a broken pipe, or a full disk
    under ``> log``, which ``gone`` is told of) is dropped, and so is everything after it. Every other
    attribute is the stream's own."""

    def __init__(self, stream: TextIO, gone: Callable[[str], None] | None = None) -> None:
        self._stream = stream
        self._gone = gone

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as error:
            self._reader_left(error)
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as error:
            self._reader_left(error)

    def _reader_left(self, error: OSError) -> None:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, self._stream.fileno())
        finally:
            os.close(null)
        if self._gone is not None and not isinstance(error, BrokenPipeError):  # a reader that left is no news
            self._gone(error.strerror or str(error))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def tolerate_readers() -> None:
    """sys.stdout and sys.stderr as ReaderMayLeave (once), escaping what their encoding lacks: only for
    the ``rgbd-mcl`` process itself, whose file descriptors these are."""
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is None or isinstance(stream, ReaderMayLeave):
            continue
        if isinstance(stream, io.TextIOWrapper):
            stream.reconfigure(errors="backslashreplace")
        setattr(sys, name, ReaderMayLeave(stream, _tell_stderr if name == "stdout" else None))


def _tell_stderr(why: str) -> None:
    sys.stderr.write(f"rgbd-mcl: warning: standard output: {why}; what the command prints there is dropped, "
                     f"the run goes on\n")
