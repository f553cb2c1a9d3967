"""Run rgbd_mcl.cli.main (or any function) in a forked child under a wall-clock and address-space limit: a
hostile input that blocks or allocates without bound then fails its test instead of hanging or swapping
the machine."""

from __future__ import annotations

import os
import resource
import signal
import sys
import tempfile
import time
from collections.abc import Callable
from typing import NamedTuple

#: Address space a child may add to what the parent already maps (numba's LLVM maps a lot up front).
EXTRA_ADDRESS_SPACE = 1 << 30


class ChildResult(NamedTuple):
    code: int  # exit status; -9 when killed for running past ``seconds``
    out: str
    err: str
    seconds: float


def _mapped_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


def run_forked(argv: list[str], seconds: float = 20.0, env: dict[str, str] | None = None) -> ChildResult:
    """``rgbd-mcl ARGV`` in a child: its exit status and output."""

    def command() -> int:
        from rgbd_mcl.cli import main

        return main(argv)

    return run_forked_call(command, seconds, env)


def run_forked_call(function: Callable[[], int], seconds: float = 20.0,
                    env: dict[str, str] | None = None) -> ChildResult:
    """``function()`` in a child, its return value as the exit status (whatever escapes it: 1, said on
    stderr as a traceback line; a decoder's abort: -6)."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.monotonic()
        pid = os.fork()
        if pid == 0:  # the child: never returns into pytest
            code = 1
            try:
                os.dup2(out.fileno(), 1)
                os.dup2(err.fileno(), 2)
                # pytest's capture replaced sys.stdout/err: write to the file descriptors themselves
                sys.stdout = open(1, "w", closefd=False)  # noqa: SIM115
                sys.stderr = open(2, "w", closefd=False)  # noqa: SIM115
                limit = _mapped_bytes() + EXTRA_ADDRESS_SPACE
                resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
                os.environ.update(env or {})
                signal.signal(signal.SIGINT, signal.default_int_handler)
                code = function()
            except BaseException as e:  # noqa: BLE001 - whatever escapes main is reported to the parent
                os.write(2, f"Traceback (escaped main): {type(e).__name__}: {e}\n".encode())
            finally:
                for stream in (sys.stdout, sys.stderr):
                    stream.flush()
                os._exit(code if isinstance(code, int) else 1)
        code = None
        while code is None:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                code = os.waitstatus_to_exitcode(status)
            elif time.monotonic() - start > seconds:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                code = -9
            else:
                time.sleep(0.01)
        elapsed = time.monotonic() - start
        out.seek(0)
        err.seek(0)
        return ChildResult(code, out.read().decode(errors="replace"), err.read().decode(errors="replace"), elapsed)
