"""Checks the commands run on their options before any work: argparse types for numbers (range and
finiteness, upper bounds from the machine) and checks that input paths are regular files and output
paths writable. Standard library only: they run before the parser's help loads anything heavy.

An argparse type that raises ArgumentTypeError becomes ``rgbd-mcl <cmd>: error: argument --x: ...``
with exit 2, so every message names its option.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from rgbd_mcl._limits import (
    MAX_POINTS,
    MAX_SEED,
    PARTICLE_LIMIT,
    LimitError,
    check_regular_file,
    max_particles,
    max_threads,
)
from rgbd_mcl._validate import decimal, shown, whole_number
from rgbd_mcl.errors import ConfigError


def whole(low: int = 0, high: int | Callable[[], int] | None = None, what: str = "") -> Callable[[str], int]:
    """An argparse type: a whole number in [low, high] (``high`` may be a function of the machine)."""

    def parse(text: str) -> int:
        top = high() if callable(high) else high
        span = f"in [{low}, {top:,}]" if top is not None else f">= {low}"
        try:
            value = whole_number(text.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number {span}{what}, got {text!r}") from None
        if value < low or (top is not None and value > top):
            raise argparse.ArgumentTypeError(f"expected a whole number {span}{what}, got {value}")
        return value

    return parse


def number(low: float | None = None, high: float | None = None, *, open_low: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number, >= low (> low with ``open_low``) and <= high."""
    if low is None:
        span = "" if high is None else f" <= {high:g}"
    else:
        span = f" {'>' if open_low else '>='} {low:g}" + ("" if high is None else f" and <= {high:g}")

    def parse(text: str) -> float:
        try:
            value = decimal(text.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a finite number{span}, got {text!r}") from None
        bad = not math.isfinite(value)
        bad = bad or (low is not None and (value <= low if open_low else value < low))
        if bad or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected a finite number{span}, got {text!r}")
        return value

    return parse


SEED = whole(0, MAX_SEED)
THREADS = whole(1, max_threads, " (the limit grows with the cores)")
PARTICLES = whole(4, max_particles, f" (the limit is {PARTICLE_LIMIT})")
POINTS = whole(1, MAX_POINTS)
#: Fastest frame rate, Hz: no depth camera streams faster (the fastest run at a few hundred).
MAX_RATE_HZ = 1000.0
RATE = number(0.0, MAX_RATE_HZ, open_low=True)
#: The simulated camera's points per frame: each is a ray traced with its four neighbours (the depth-edge
#: rule), so 10^7 took minutes a frame; a VGA image has 307,200 pixels.
SIM_POINTS = whole(1, 100_000)
POSITIVE = whole(1)
ITERATIONS = whole(1, 10**9)
POSITIVE_NUMBER = number(0.0, open_low=True)
#: Map voxel edge, metres: no depth camera or scanner resolves below a millimetre; above a metre a room is
#: a handful of points.
VOXEL = number(0.001, 1.0)
#: The simulated apartment's: its map is rendered at 160x120 (about a centimetre between readings at 2 m)
#: and keeps a voxel only when hit twice (sim.mapping.MapConfig.min_count), which below 5 mm few are
#: (`demo --quick --voxel 0.002`: 49,257 points and 26.7 cm ATE, against 707k and 0.4 cm at 0.01).
SIM_VOXEL_MIN = 0.005
SIM_VOXEL = number(SIM_VOXEL_MIN, 1.0)


# ------------------------------------------------------------------------------------------------ paths


def input_file(path: Path | None, option: str, what: str = "file") -> None:
    """``path`` (when given) must exist and be a regular file: no FIFO (a read would block), device or
    directory."""
    if path is None:
        return
    try:
        check_regular_file(path)
    except FileNotFoundError:
        raise ConfigError(f"{option} {path}: no such {what}") from None
    except (OSError, LimitError) as e:
        raise ConfigError(f"{option} {path}: {getattr(e, 'strerror', None) or e}") from None


def _nearest_existing(path: Path) -> Path:
    probe = path.absolute()
    while not os.path.lexists(probe) and probe != probe.parent:
        probe = probe.parent
    return probe


def _probe_writable(folder: Path, what: str) -> None:
    """Create and drop a temporary file in ``folder``: the one test that also holds for root and for
    read-only mounts (os.access says yes to root on both)."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as e:
        raise ConfigError(f"{what}: cannot write in {folder}: {e.strerror or e}") from None


def output_dir(path: Path | None, option: str, what: str = "") -> None:
    """``path`` (when given) is, or can be made, a writable folder; nothing is created here."""
    if path is None:
        return
    what = what or f"{option} {path}"
    existing = _nearest_existing(path)
    if not existing.is_dir():
        kind = "a file" if existing.exists() else "not a folder"
        where = "" if existing == path.absolute() else f" ({existing} is {kind})"
        raise ConfigError(f"{what}: expected a folder (or a new one's name){where or f'; it is {kind}'}")
    _probe_writable(existing, what)


def path_arg(text: str) -> Path:
    """An argparse type for a path: not empty (Path('') is the working folder, which no one typing '' means)."""
    if not text:
        raise argparse.ArgumentTypeError("expected a path, got ''")
    return Path(text)


def new_file_arg(text: str) -> Path:
    """An argparse type for a file to write: a path not ending in a separator (Path drops it, so 'out/'
    would write a file named 'out')."""
    if text.endswith(("/", os.sep)):
        raise argparse.ArgumentTypeError(f"expected a file name, got {text!r}, a folder's")
    return path_arg(text)


def distinct_outputs(*outputs: tuple[str, Path | None]) -> None:
    """Options that each write their own file or folder name different ones: given one path, the second
    writer failed after the run (a bag folder where the JSON goes) or replaced the first's file."""
    seen: dict[Path, str] = {}
    for option, path in outputs:
        if path is None:
            continue
        key = Path(os.path.abspath(path))
        if key in seen:
            raise ConfigError(f"{seen[key]} and {option}: both {path}; expected a file of its own for each")
        seen[key] = option


def output_file(path: Path | None, option: str) -> None:
    """``path`` (when given) is a new file that can be written: nothing there (a user's file is never
    overwritten), and its nearest existing parent a writable folder."""
    if path is None:
        return
    what = f"{option} {path}"
    if path.is_dir():
        raise ConfigError(f"{what}: is a folder; expected a file name")
    if os.path.lexists(path):
        raise ConfigError(f"{what}: exists; give a new name (nothing is overwritten)")
    output_dir(path.absolute().parent, option, what)


def utf8_names(*paths: tuple[str, Path | None]) -> None:
    """(option, path) pairs whose paths a YAML file this command writes will name: YAML is UTF-8, so a
    name with bytes that are not (Python holds them as surrogates) is refused by option, before any work."""
    for option, path in paths:
        if path is None:
            continue
        try:
            str(path).encode("utf-8")
        except UnicodeEncodeError:
            raise ConfigError(f"{option} {shown(path)}: a file name that is not UTF-8; the YAML this writes names "
                              f"it, and YAML is UTF-8: rename it") from None
