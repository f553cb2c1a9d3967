"""The ``rgbd-mcl`` command line: thin commands over library functions.

Each command group lives in its own module with a ``register(subparsers)`` function. This is the one
place where the package's errors become a one-line message and exit code 2.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from importlib import import_module

from rgbd_mcl.errors import RgbdMclError

#: Command modules, each adding its sub-commands to the parser.
COMMAND_MODULES = ("rgbd_mcl.cli.demo", "rgbd_mcl.cli.map", "rgbd_mcl.cli.bench", "rgbd_mcl.cli.ros2",
                   "rgbd_mcl.cli.localize", "rgbd_mcl.cli.eval", "rgbd_mcl.cli.odometry")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rgbd-mcl", description="Monte Carlo localization from RGBD frames in a coloured 3D map."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        import_module(name).register(sub)
    return parser


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # SIGTERM unwinds like Ctrl-C, so commands close their files and write what they have.
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args.run(args) or 0)
    except RgbdMclError as error:
        print(f"rgbd-mcl: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("rgbd-mcl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
