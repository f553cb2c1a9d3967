"""The ``rgbd-mcl`` command line: thin commands over library functions.

Each command group lives in its own module with a ``register(subparsers)`` function. This is the one
boundary between the package and the user: bad input becomes one line naming the file, field or option
(exit 2), an interrupt at any moment exits 130, and anything else is an internal error (exit 1) that
says where to report it; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import traceback
import warnings
from collections.abc import Sequence
from importlib import import_module
from typing import NoReturn

from rgbd_mcl._startup import SIGNALS as _SIGNALS
from rgbd_mcl._startup import exit_interrupted as _exit_interrupted
from rgbd_mcl._startup import is_the_command as _is_the_command
from rgbd_mcl.cli import interrupts
from rgbd_mcl.cli.inputs import UP_AXES
from rgbd_mcl.cli.streams import tolerate_readers
from rgbd_mcl.errors import ConfigError, RgbdMclError, os_error_message

#: Where an internal error should be reported.
REPORT_TO = "https://github.com/rgbd-mcl/rgbd-mcl/issues"

#: Command modules, each adding its sub-commands to the parser.
COMMAND_MODULES = ("rgbd_mcl.cli.demo", "rgbd_mcl.cli.map", "rgbd_mcl.cli.bench", "rgbd_mcl.cli.ros2",
                   "rgbd_mcl.cli.localize", "rgbd_mcl.cli.calibrate", "rgbd_mcl.cli.eval", "rgbd_mcl.cli.odometry", "rgbd_mcl.cli.plot",
                   "rgbd_mcl.cli.sim")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rgbd-mcl")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown"


def _memory_size(text: str) -> int:
    from rgbd_mcl._limits import parse_size

    try:
        return parse_size(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


class _Parser(argparse.ArgumentParser):
    """argparse's parser, refusing in one line like every other refusal: its usage block, two dozen lines
    before the message for localize, is what --help shows. Subcommands' parsers are of this class too."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="rgbd-mcl", description="Monte Carlo localization from RGBD frames in a coloured 3D map."
    )
    parser.add_argument("--debug", action="store_true", help="show the traceback of an internal error")
    parser.add_argument(
        "--memory-budget", type=_memory_size, default=None, metavar="SIZE",
        help="most memory one map, image or text input may take, e.g. 2G "
        "(default $RGBD_MCL_MEMORY_BUDGET or a quarter of RAM)",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        import_module(name).register(sub)
    return parser


def joined_values(argv: list[str]) -> list[str]:
    """``--up -z`` as ``--up=-z``, ``--origin -1,0,0`` as ``--origin=-1,0,0``: argparse takes a value that
    starts with '-' for an option ("expected one argument") unless it is a plain negative number, though
    the help offers -z and a scan's origin or a scale error may well be negative (-1e-3 included)."""
    out: list[str] = []
    for arg in argv:
        option = out[-1] if out else ""
        negative = len(arg) > 1 and arg[0] == "-" and (arg[1].isdigit() or arg[1] == ".")
        long_option = option.startswith("--") and option != "--" and "=" not in option
        if long_option and (negative or (option == "--up" and arg in UP_AXES)):
            out[-1] = f"{option}={arg}"
        else:
            out.append(arg)
    return out


def _message(error: BaseException) -> str:
    text = str(error) or type(error).__name__
    return " ".join(text.split())  # one line, whatever the exception held


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; the exit status: 0 done, 2 bad input, 130 interrupted, 1 internal error."""
    previous: dict[int, object] = {}
    unraisable_hook = sys.unraisablehook
    debug = "--debug" in (sys.argv[1:] if argv is None else argv)
    from rgbd_mcl._limits import memory_budget_override, set_memory_budget

    budget = memory_budget_override()  # a command's --memory-budget ends with it (tests run many in one process)
    if _is_the_command():
        tolerate_readers()  # `rgbd-mcl ... | head`, an ASCII terminal: the run goes on, its files whole
    try:
        try:
            if threading.current_thread() is threading.main_thread():
                # SIGTERM unwinds like Ctrl-C, so commands close their files and write what they have.
                interrupts.reset()
                sys.unraisablehook = interrupts.quiet_unraisable
                for s in _SIGNALS:
                    previous[s] = signal.signal(s, interrupts.interrupt)
            args = build_parser().parse_args(joined_values(list(sys.argv[1:] if argv is None else argv)))
            from rgbd_mcl._limits import check_thread_environment, environment_budget

            try:  # a value the user set, silently replaced, would mislead
                check_thread_environment()
                if args.memory_budget is None:
                    environment_budget()
            except ValueError as error:
                raise ConfigError(str(error)) from None
            if args.memory_budget is not None:
                set_memory_budget(args.memory_budget)
            from rgbd_mcl.cli.options import show_warning

            with warnings.catch_warnings():
                warnings.showwarning = show_warning  # one "rgbd-mcl: warning: ..." line each
                from rgbd_mcl._cache import jit_disabled

                if jit_disabled():
                    warnings.warn("NUMBA_DISABLE_JIT is set: the kernels run as plain Python, many times slower "
                                  "(a localize of seconds runs for minutes)", stacklevel=1)
                return int(args.run(args) or 0)
        finally:
            # From here on (messages, shutdown), a further signal ends the process at once.
            for s in previous:
                signal.signal(s, _exit_interrupted)  # type: ignore[arg-type]
    except SystemExit as e:  # argparse: --help (0) and usage errors (2)
        return e.code if isinstance(e.code, int) else 2
    except KeyboardInterrupt:
        _say("rgbd-mcl: interrupted")
        return 130
    except RgbdMclError as error:
        _say(f"rgbd-mcl: error: {_message(error)}")
        return 2
    except MemoryError:
        _say("rgbd-mcl: error: out of memory; lower --particles or the input's size, or raise --memory-budget")
        return 2
    except OSError as error:  # a file that vanished, a full disk, a folder the checks could not foresee
        _say(f"rgbd-mcl: error: {os_error_message(error)}")
        return 2
    except Exception as error:  # noqa: BLE001 - the boundary: every other error is a defect to report
        if interrupts.interrupted(error):  # the handler's raise, landed inside a compiled call
            _say("rgbd-mcl: interrupted")
            return 130
        if debug:
            traceback.print_exc()
        _say(f"rgbd-mcl: internal error: {type(error).__name__}: {_message(error)}")
        _say(f"please report it at {REPORT_TO} with the command line"
             + ("" if debug else " and the output of the same command with --debug"))
        return 1
    finally:
        if _is_the_command():
            # Shutdown: Python puts its own handlers back to the default, which would end the process
            # by the signal (exit -2); ignored, the exit status is the one main returns.
            for s in _SIGNALS:
                signal.signal(s, signal.SIG_IGN)
        else:  # back to the caller's handlers (tests, notebooks) and memory budget
            sys.unraisablehook = unraisable_hook
            set_memory_budget(budget)
            for s, handler in previous.items():
                signal.signal(s, handler)  # type: ignore[arg-type]


def _say(line: str) -> None:
    """A line to stderr on its own line, even after a progress bar left the cursor mid-line."""
    try:
        sys.stdout.flush()
        sys.stderr.write(("\n" if _cursor_mid_line() else "") + line + "\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass


def _cursor_mid_line() -> bool:
    # tqdm leaves its bar on the terminal's last line with a carriage return; only a terminal has that
    try:
        return sys.stderr.isatty()
    except (OSError, ValueError):
        return False


if __name__ == "__main__":
    sys.exit(main())
