"""Standard output and error that a reader may close (``rgbd-mcl localize ... | head``, a pager quit, a
log viewer stopped): the command's work is its files, so a reader that leaves must not end a run
that is half done.

The first broken pipe on a stream points its file descriptor at /dev/null: what the command prints
from then on, and the interpreter's last flush, go nowhere, and the run goes on to its status and exit
code as if the reader had stayed.
"""

from __future__ import annotations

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


def tolerate_leaving_readers() -> None:
    """sys.stdout and sys.stderr as ReaderMayLeave (once): only for the ``rgbd-mcl`` process itself, whose
    file descriptors these are."""
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is not None and not isinstance(stream, ReaderMayLeave):
            setattr(sys, name, ReaderMayLeave(stream))
