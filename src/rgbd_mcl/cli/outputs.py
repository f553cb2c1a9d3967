"""What a run writes besides its trajectory: particle snapshots, a Rerun recording, a ROS 2 bag, plots,
and the status its summary ends with.

Shared by ``demo`` and ``localize``. Only the standard library at import time (``--help`` stays light).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import warnings
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

from rgbd_mcl._files import creating
from rgbd_mcl.cli import interrupts, validate
from rgbd_mcl.errors import ConfigError, os_error_message

#: Default of --save-particles: a snapshot every this many iterations.
SNAPSHOT_EVERY = 10


def add_output_arguments(p: argparse.ArgumentParser) -> None:
    """--save-particles, --rerun and --no-plots."""
    p.add_argument("--save-particles", type=validate.whole(0), default=SNAPSHOT_EVERY, metavar="EVERY",
                   help=f"particle snapshots every EVERY iterations, plus the first, converged and last, in "
                        f"particles.npz (default {SNAPSHOT_EVERY}; 0: none)")
    p.add_argument("--rerun", type=validate.new_file_arg, default=None, metavar="FILE.rrd",
                   help="write an interactive 3-D recording for the Rerun viewer (extra 'rerun')")
    p.add_argument("--no-plots", action="store_true", help="do not write the run's plots")


def check_outputs(args: argparse.Namespace) -> None:
    """--out, --json, --rerun and --out-bag (``localize``'s): writable, new where they are files or a bag, and
    their extras installed; checked before the run folder exists, so a refusal leaves nothing behind."""
    bag = getattr(args, "out_bag", None)
    validate.distinct_outputs(("--json", args.json), ("--rerun", args.rerun), ("--out-bag", bag))
    validate.output_dir(args.out, "--out")
    validate.output_file(args.json, "--json")
    validate.output_file(args.rerun, "--rerun")
    if bag is None and getattr(args, "out_bag_storage", None) is not None:  # it chose the storage of nothing
        raise ConfigError("--out-bag-storage: the storage of --out-bag's bag; give --out-bag FOLDER too")
    if bag is not None:  # a new folder
        if os.path.lexists(bag):
            raise ConfigError(f"--out-bag {bag}: exists; give a new name (nothing is overwritten)")
        validate.output_dir(Path(bag).absolute().parent, "--out-bag", f"--out-bag {bag}")
    for option, path, module, package, extra in (("--rerun", args.rerun, "rerun", "rerun-sdk", "rerun"),
                                                  ("--out-bag", bag, "rosbags", "rosbags", "rosbag")):
        if path is not None and importlib.util.find_spec(module) is None:
            raise ConfigError(f"{option} needs {package}: pip install 'rgbd-mcl[{extra}]'")


@contextmanager
def run_status(run_dir: Path, summary: dict[str, Any], seen: list[Any]) -> Iterator[None]:
    """The run folder's summary ends as done (``mark_done``, inside the block), interrupted or failed,
    whatever ends the run: a further signal waits until the status is written. What fails after the run
    is done (its plots) leaves it done."""
    from rgbd_mcl.pipeline.results import overwrite_json, write_json
    from rgbd_mcl.pipeline.run import accuracy_summary, timing_summary

    try:
        yield
    except BaseException as error:
        if summary.get("status") != "done":
            with interrupts.signals_deferred():
                if interrupts.interrupted(error):
                    summary.update(accuracy_summary(seen), **timing_summary(seen), status="interrupted")
                else:
                    summary.update(status="failed", error=" ".join(str(error).split()) or type(error).__name__)
                summary["iterations"] = len(seen)
                try:
                    write_json(run_dir / "summary.json", summary)
                except OSError:  # a full disk: it said "running" for good
                    overwrite_json(run_dir / "summary.json", summary)
        raise


def keep(writer: Any, seen: list[Any], record: Any, step: Any) -> None:
    """One iteration written whole (a signal waits for it) and kept for the summary; then the run stops
    here if a signal came whose own raise was swallowed (rgbd_mcl.cli.interrupts)."""
    with interrupts.signals_deferred():
        writer.write(record, step)
        seen.append(record)
    interrupts.check()


def mark_done(run_dir: Path, summary: dict[str, Any], figures: dict[str, Any], json_path: Path | None) -> None:
    """The finished run's figures and status "done", unless a signal came (then it is interrupted); then
    ``latest`` points at the run and --json gets the summary."""
    from rgbd_mcl.pipeline.results import link_latest, write_json

    interrupts.check()
    with interrupts.signals_deferred():
        summary.update(figures, status="done")
        write_json(run_dir / "summary.json", summary)
    link_latest(run_dir)
    if json_path is not None:
        with creating(json_path) as tmp:
            write_json(tmp, summary)


@contextmanager
def run_observers(args: argparse.Namespace, run_dir: Path, name: str) -> Iterator[list[Any]]:
    """The observers the options ask for (checked by ``check_outputs``), closed (last snapshot, recording
    flushed) on the way out, also after an interrupt."""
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
    """The run's plots (rgbd_mcl.viz.run_plots), when matplotlib is installed and --no-plots is not given.
    A figure that cannot be written (a full disk) is a warning: the run itself is done and whole."""
    if args.no_plots or importlib.util.find_spec("matplotlib") is None:
        return []
    from rgbd_mcl.viz.run_plots import plot_run

    try:
        return plot_run(run_dir, point_map=point_map)
    except OSError as e:
        warnings.warn(f"the run's figures were not written ({os_error_message(e)}); the run is "
                      f"done and its files whole: `rgbd-mcl plot {run_dir}` draws them", stacklevel=1)
        return []
