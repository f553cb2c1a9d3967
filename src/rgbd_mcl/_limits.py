"""Resource limits shared by the decoders and the command line: the memory budget, the core count and
bounded reads of regular files. Standard library only, so the CLI can check options before any heavy
import.

A crafted file of a few megabytes can declare gigabytes (a compressed PCD, a deflated NPZ member, a PNG
header); every decoder compares what it is about to allocate with :func:`memory_budget` first.
"""

from __future__ import annotations

import math
import numbers
import os
import stat
import tokenize
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from rgbd_mcl._validate import decimal

_ENV = "RGBD_MCL_MEMORY_BUDGET"
_UNITS = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
_budget: int | None = None


def parse_size(text: str) -> int:
    """Bytes from "512M", "2G", "1.5g" or a plain number of bytes, at most the machine's memory (a budget
    beyond it would let an input swap the machine to a standstill before it is refused); ValueError on
    anything else."""
    t = text.strip().upper().removesuffix("B")
    factor = _UNITS.get(t[-1:], 1)
    try:  # a number as files and command lines write it: no "1_5"; "inf" and "nan" are refused below
        number = decimal(t[:-1] if factor > 1 else t) * factor
    except ValueError:
        number = float("nan")
    if not number > 0 or number >= 1 << 62:
        raise ValueError(f"expected a positive size such as 512M or 2G, got {_quoted(text)}")
    if number > total_memory():
        raise ValueError(f"expected at most this machine's memory ({total_memory() / (1 << 30):.1f}G), got {_quoted(text)}")
    return int(number)


def total_memory() -> int:
    """Physical memory in bytes (4 GiB when the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 4 << 30


def memory_budget() -> int:
    """Bytes one map, image or text input may take: set_memory_budget(), else $RGBD_MCL_MEMORY_BUDGET,
    else a quarter of physical memory."""
    if _budget is not None:
        return _budget
    try:
        env = environment_budget()
    except ValueError:
        env = None  # the command line refuses a bad value; the library falls back to the default
    return total_memory() // 4 if env is None else env


def environment_budget() -> int | None:
    """$RGBD_MCL_MEMORY_BUDGET in bytes (None when unset or empty); ValueError naming it when malformed
    (blanks too: they are a value someone meant, not an unset variable)."""
    env = os.environ.get(_ENV, "")
    if not env:
        return None
    try:
        return parse_size(env)
    except ValueError as error:
        raise ValueError(f"${_ENV}: {error}") from None


def set_memory_budget(nbytes: int | None) -> None:
    """Override the budget for this process (None: back to the default)."""
    global _budget
    _budget = nbytes


def memory_budget_override() -> int | None:
    """The override set_memory_budget put in force, if any (a caller puts it back after a command)."""
    return _budget


def cores() -> int:
    """Cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def max_threads() -> int:
    """Most worker threads an executor may start: oversubscribing a few times is a study, beyond that a
    mistake (a create-join executor with 100,000 threads per phase never finishes)."""
    return max(64, 8 * cores())


#: The size of numba's thread pool, which the prange strategy runs on; numba reads it at its import.
_THREADS_ENV = "NUMBA_NUM_THREADS"


def check_thread_environment() -> None:
    """ValueError naming $NUMBA_NUM_THREADS when it is set but not a thread count max_threads() allows:
    numba ignores a malformed one with a traceback on stderr and fails on 0 at the first parallel loop."""
    env = os.environ.get(_THREADS_ENV)
    if env is None:
        return
    threads = int(env) if env.isascii() and env.isdigit() and len(env) <= 9 else 0
    if not 1 <= threads <= max_threads():
        raise ValueError(f"${_THREADS_ENV}: expected a whole number of threads from 1 to {max_threads()}, "
                         f"got {_quoted(env)}")


def _quoted(text: str, most: int = 40) -> str:
    """A value a user gave, quoted for a message and cut to ``most`` characters (an environment variable
    may hold thousands)."""
    return repr(text) if len(text) <= most else repr(text[: most - 3] + "...")


#: Bytes one particle costs at the peak of a run, the most of the measured cases with a quarter to spare
#: (benchmarks/bench_memory.py, two runs: planar 75-227, 6-DOF 231-232, 6-DOF on a frame whose motion
#: noise widened, which doubles the set, 428-491): the particle count is bounded by memory_budget() / this.
BYTES_PER_PARTICLE = 640
#: Where the particle limit comes from, as refusals say it.
PARTICLE_LIMIT = f"the memory budget / {BYTES_PER_PARTICLE} bytes"
#: Most depth units per metre: micrometres (a 16-bit PNG then spans 6.5 cm); beyond it every reading is
#: a fraction of a millimetre and every frame empty.
MAX_DEPTH_SCALE = 1e6
#: Fewest depth units per metre: whole metres. Below it one unit is more than a metre, which no depth
#: camera measures in (1e-300 made every depth infinite, and a map of nothing).
MIN_DEPTH_SCALE = 1.0
#: What a depth scale must be, as refusals say it.
DEPTH_SCALE_RANGE = f"depth units per metre, from {MIN_DEPTH_SCALE:g} to {MAX_DEPTH_SCALE:g}"


def is_depth_scale(value: object) -> bool:
    """Whether ``value`` is a finite number of depth units per metre within DEPTH_SCALE_RANGE."""
    return (isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
            and MIN_DEPTH_SCALE <= value <= MAX_DEPTH_SCALE)


#: Farthest position a trajectory or map may hold (m): any frame on Earth, UTM's included, is well inside
#: it; beyond it a pose is a corrupt number that would carry every particle to infinity, and a map point
#: one of a binary body read with the wrong byte order or type.
MAX_POSITION_M = 1e8
#: Quaternions whose norm is within this of 1 are normalised (files print few digits); others are errors
#: wherever one is read (TUM files, options, ROS messages), as tf2 refuses them.
QUAT_NORM_TOL = 1e-2
#: The farthest depth limit taken (m): a camera's range is metres, not kilometres.
MAX_DEPTH_LIMIT_M = 1000.0
#: The nearest depth limit taken (m): no depth camera measures nearer, so a limit below it (0.01) left
#: every frame of a run without a point, only predicted, with a warning and exit 0.
MIN_DEPTH_LIMIT_M = 0.1
#: Seeds are 32-bit, as the summary files and numpy's SeedSequence take them.
MAX_SEED = 2**32 - 1
#: Most points one frame may give the filter: a 4000x2500 image's every pixel (the paper takes 100-500).
MAX_POINTS = 10_000_000


def max_particles() -> int:
    return max(4, memory_budget() // BYTES_PER_PARTICLE)


class LimitError(ValueError):
    """A file is not a regular file, or larger than the budget allows."""


def read_regular_file(path: Path, limit: int | None = None) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (default the memory budget).

    FIFOs, devices and directories are refused before reading (a FIFO would block, /dev/zero never
    ends), and the read itself stops one byte past the limit, so a file growing meanwhile cannot
    exhaust memory either. OSError passes through for the caller to name."""
    limit = memory_budget() if limit is None else limit
    # O_NONBLOCK: opening a FIFO must not wait for a writer before fstat can refuse it
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    with open(fd, "rb", buffering=0) as f:
        info = os.fstat(fd)
        _require_regular(info.st_mode)
        os.set_blocking(fd, True)
        chunks, total = [], 0
        # sized from st_size, not the limit: one read(limit) would reserve the whole budget up front
        want = min(info.st_size, limit) + 1
        while total <= limit:
            chunk = f.read(max(want - total, 1 << 20))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
    if total > limit:
        raise LimitError(f"larger than the memory budget of {limit:,} bytes (--memory-budget)")
    return b"".join(chunks)


def check_regular_file(path: Path) -> None:
    """Raise LimitError unless ``path`` is a regular file (stat without opening: a FIFO would block)."""
    _require_regular(os.stat(path).st_mode)


def _require_regular(mode: int) -> None:
    if not stat.S_ISREG(mode):
        kind = "a directory" if stat.S_ISDIR(mode) else "not a regular file (a FIFO or device?)"
        raise LimitError(f"expected a regular file, found {kind}")


#: What numpy and zipfile raise on a damaged archive; numpy parses .npy headers with ast.literal_eval, hence
#: SyntaxError, tokenize.TokenError, TypeError and the recursion and memory errors a crafted header can raise.
NPZ_ERRORS = (ValueError, TypeError, SyntaxError, tokenize.TokenError, RecursionError, MemoryError, OSError,
              EOFError, KeyError, zipfile.BadZipFile, NotImplementedError, RuntimeError)
#: Deflate ratio above which an archive member is a decompression bomb, not data: measured point clouds
#: and particle sets compress 1.1-3x, a member of zeros 1000x; at this ratio a 10 MB file inflates to 500 MB.
MAX_INFLATION = 50


def check_inflation(info: zipfile.ZipInfo, name: str) -> None:
    """LimitError when the archive member ``info`` (the array ``name``) inflates more than MAX_INFLATION-fold."""
    if info.compress_type != zipfile.ZIP_STORED and info.file_size > MAX_INFLATION * info.compress_size + 4096:
        raise LimitError(f"array {name!r} inflates {info.file_size // max(info.compress_size, 1)}-fold; real data "
                         f"compresses at most {MAX_INFLATION}-fold (a decompression bomb, or all values alike)")


def read_npy(stream: IO[bytes], name: str, check: Callable[[tuple[int, ...], Any], None] | None = None,
             kinds: str = "buif") -> Any:
    """One numeric .npy array from ``stream`` (an .npz member): its header read first, ``check(shape,
    dtype)`` and the memory budget applied to what it declares, then inflated straight into the array
    and no further than the declared size, so a member of deflated zeros cannot grow past its claim and
    a claim past the budget is refused before any of it is inflated. Its dtype is of ``kinds`` (numpy's
    kind letters: numbers by default; objects are never unpickled). LimitError (a ValueError) naming the
    array ``name`` otherwise."""
    import numpy as np

    version = np.lib.format.read_magic(stream)
    read_header = {(1, 0): np.lib.format.read_array_header_1_0,
                   (2, 0): np.lib.format.read_array_header_2_0}.get(version)  # fmt: skip
    if read_header is None:
        raise LimitError(f"array {name!r} has .npy version {version}")
    shape, fortran, dtype = read_header(stream)
    if dtype.hasobject or dtype.kind not in kinds:
        expected = "numbers" if kinds == "buif" else f"numpy kind {' or '.join(kinds)}"
        raise LimitError(f"array {name!r} has dtype {dtype}; expected {expected} (objects are never unpickled)")
    if check is not None:
        check(shape, dtype)
    count = int(np.prod(shape, dtype=object))
    if count * dtype.itemsize > memory_budget():
        raise LimitError(f"array {name!r} declares shape {shape}, {count * dtype.itemsize:,} bytes: more than the "
                         f"memory budget of {memory_budget():,} bytes (--memory-budget)")
    array = np.empty(count, dtype)
    view = memoryview(array).cast("B")
    got = 0
    while got < len(view):
        n = stream.readinto(view[got:])  # type: ignore[attr-defined]
        if not n:
            break
        got += n
    if got != len(view):
        raise LimitError(f"array {name!r} declares shape {shape} ({len(view)} bytes) but holds {got} bytes")
    return array.reshape(shape, order="F" if fortran else "C")
