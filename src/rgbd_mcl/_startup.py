"""Signals while the ``rgbd-mcl`` command starts: imported first by the package, so a Ctrl-C during
the imports leaves quietly with exit 130 instead of a KeyboardInterrupt traceback. Only when this process
is the command itself: importing the package (tests, notebooks) leaves their handlers alone."""

from __future__ import annotations

import os
import signal
import sys
import threading


def handled_signals() -> tuple[int, ...]:
    """SIGINT, SIGTERM and SIGHUP (the terminal or ssh session closed: a run left "running" for good),
    SIGHUP only where it is not ignored already, as ``nohup`` asks."""
    hup = getattr(signal, "SIGHUP", None)
    ignored = hup is None or signal.getsignal(hup) is signal.SIG_IGN
    return (signal.SIGINT, signal.SIGTERM) + (() if ignored else (hup,))


SIGNALS = handled_signals()


def exit_interrupted(signum: int, frame: object) -> None:
    """Nothing is open that needs closing (start-up, or the final messages): leave at once."""
    try:
        sys.stdout.flush()
        os.write(2, b"rgbd-mcl: interrupted\n")
    finally:
        os._exit(130)


def is_the_command() -> bool:
    """Whether this process is ``rgbd-mcl`` (or ``python -m rgbd_mcl``), on its main thread."""
    script = sys.argv[0] if sys.argv else ""
    ours = os.path.basename(script) == "rgbd-mcl" or script.endswith(os.path.join("rgbd_mcl", "__main__.py"))
    return ours and threading.current_thread() is threading.main_thread()


if is_the_command():
    for _s in SIGNALS:
        signal.signal(_s, exit_interrupted)
