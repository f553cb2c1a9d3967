"""SIGINT, SIGTERM and SIGHUP while a command runs: the first one unwinds the command like Ctrl-C, and none is lost.

A handler's KeyboardInterrupt can be raised where Python swallows it: inside a ctypes callback (numba's
compile cache notifies LLVM through one), a ``__del__`` or a weakref callback, which print "Exception
ignored" and carry on. So every signal is also recorded, and the run loop asks ``check`` once a frame and
once more before it calls a run done. A signal that comes while the command is already unwinding is only
recorded: raised again, it could cut short the writing of the interrupted run's summary.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from rgbd_mcl._startup import SIGNALS

_caught: list[int] = []


def reset() -> None:
    """Forget earlier signals: a new command starts (tests run several in one process)."""
    _caught.clear()


def interrupt(signum: int, frame: object) -> None:
    """The command's handler: the first signal raises KeyboardInterrupt, every one is recorded."""
    first = not _caught
    _caught.append(signum)
    if first:
        raise KeyboardInterrupt(f"signal {signum}")


def quiet_unraisable(unraisable: Any) -> None:
    """``sys.unraisablehook`` while a command runs: once a signal came, a swallowed raise of ours is not
    printed (it is recorded, and ``check`` raises it again), nor what a finalizer raises about an object
    our raise cut short (a ZipFile interrupted in its constructor fails in its ``__del__``); anything
    else is printed, as Python would."""
    ours = isinstance(unraisable.exc_value, KeyboardInterrupt)
    finalizer = getattr(unraisable.object, "__name__", None) == "__del__"
    if not (_caught and (ours or finalizer)):
        sys.__unraisablehook__(unraisable)


def interrupted(error: BaseException) -> bool:
    """Whether ``error`` is the interrupt: a KeyboardInterrupt, or an error raised from one. When the
    handler's raise lands while numba's dispatcher returns from a kernel, Python reports "SystemError:
    CPUDispatcher(...) returned a result with an exception set", whose cause is the KeyboardInterrupt."""
    cause: BaseException | None = error
    while cause is not None:
        if isinstance(cause, KeyboardInterrupt):
            return True
        cause = cause.__cause__
    return False


def check() -> None:
    """Raise KeyboardInterrupt when a signal came and its own raise was swallowed."""
    if _caught:
        raise KeyboardInterrupt(f"signal {_caught[0]}")


@contextmanager
def signals_deferred() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP wait until the block is done: an interrupted run's files then agree line for
    line with each other and with its summary. Python-level, so it works whichever thread the OS picks."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []
    previous = {s: signal.signal(s, lambda signum, frame: held.append(signum)) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if held:
            handler = previous[signal.Signals(held[0])]
            if callable(handler):
                handler(held[0], None)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), held[0])
