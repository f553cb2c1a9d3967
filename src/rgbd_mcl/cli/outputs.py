"""What a run writes besides its trajectory: particle snapshots, a Rerun recording, plots.

Shared by ``demo`` and ``localize``. Only the standard library at import time (``--help`` stays light).
"""

from __future__ import annotations

import argparse
import importlib.util
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

from rgbd_mcl.errors import ConfigError

#: Default of --save-particles: a snapshot every this many iterations.
SNAPSHOT_EVERY = 10


def add_output_arguments(p: argparse.ArgumentParser) -> None:
    """--save-particles, --rerun and --no-plots."""
    p.add_argument("--save-particles", type=int, default=SNAPSHOT_EVERY, metavar="EVERY",
                   help=f"particle snapshots every EVERY iterations, plus the first, converged and last, in "
                        f"particles.npz (default {SNAPSHOT_EVERY}; 0: none)")
    p.add_argument("--rerun", type=Path, default=None, metavar="FILE.rrd",
                   help="write an interactive 3-D recording for the Rerun viewer (extra 'rerun')")
    p.add_argument("--no-plots", action="store_true", help="do not write the run's plots")


@contextmanager
def run_observers(args: argparse.Namespace, run_dir: Path, name: str) -> Iterator[list[Any]]:
    """The observers the options ask for, closed (last snapshot, recording flushed) on the way out,
    also after an interrupt."""
    if args.save_particles < 0:
        raise ConfigError(f"--save-particles: expected a whole number of iterations >= 0, got {args.save_particles}")
    if args.rerun is not None and args.rerun.exists():
        raise ConfigError(f"--rerun: {args.rerun} exists; give a new file name (nothing is overwritten)")
    with ExitStack() as stack:
        observers: list[Any] = []
        if args.save_particles:
            from rgbd_mcl.pipeline.snapshots import FILE_NAME, ParticleSnapshots

            observers.append(stack.enter_context(ParticleSnapshots(run_dir / FILE_NAME, args.save_particles)))
        if args.rerun is not None:
            from rgbd_mcl.recording import RerunRecorder

            observers.append(stack.enter_context(RerunRecorder(args.rerun, name)))
        yield observers


def write_plots(args: argparse.Namespace, run_dir: Path, point_map: Any = None) -> list[Path]:
    """The run's plots (rgbd_mcl.viz.run_plots), when matplotlib is installed and --no-plots is not given."""
    if args.no_plots or importlib.util.find_spec("matplotlib") is None:
        return []
    from rgbd_mcl.viz.run_plots import plot_run

    return plot_run(run_dir, point_map=point_map)
