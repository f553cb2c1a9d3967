"""Standard output and error as the command leaves them to whoever reads: the command's work is its
files, so what becomes of its printed lines must not end a run that is half done.

- A reader may close them (``rgbd-mcl localize ... | head``, a pager quit, a log viewer stopped): the
  first broken pipe on a stream points its file descriptor at /dev/null; what the command prints from
  then on, and the interpreter's last flush, go nowhere, and the run goes on to its status and exit
  code as if the reader had stayed.
- A reader may not take UTF-8 (``PYTHONIOENCODING=ascii``, a C locale Python cannot coerce): a
  character its encoding lacks (a folder named ``données``) is written as a backslash escape, as
  stderr does by default, not raised.
"""

from __future__ import annotations

import io
import os
import sys
from typing import Any, TextIO


class ReaderMayLeave:
    """A text stream whose reader may go away: writes and flushes that meet a broken pipe are dropped,
    and so is everything after them. Every other attribute is the stream's own."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._reader_left()
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._reader_left()

    def _reader_left(self) -> None:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, self._stream.fileno())
        finally:
            os.close(null)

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
        setattr(sys, name, ReaderMayLeave(stream))
