"""Resource limits shared by the decoders and the command line: the memory budget, the core count and
bounded reads of regular files. Standard library only, so the CLI can check options before any heavy
import.

A crafted file of a few megabytes can declare gigabytes (a compressed PCD, a deflated NPZ member, a PNG
header); every decoder compares what it is about to allocate with :func:`memory_budget` first.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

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
        raise ValueError(f"expected a positive size such as 512M or 2G, got {text!r}")
    if number > total_memory():
        raise ValueError(f"expected at most this machine's memory ({total_memory() / (1 << 30):.1f}G), got {text!r}")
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


def cores() -> int:
    """Cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def max_threads() -> int:
    """Most worker threads an executor may start: oversubscribing a few times is a study, beyond that a
    mistake (a create-join executor with 100,000 threads per phase never finishes)."""
    return max(64, 8 * cores())


#: Bytes one particle costs at the peak of a run, the most of the measured cases with a quarter to spare
#: (benchmarks/bench_memory.py, two runs: planar 75-227, 6-DOF 231-232, 6-DOF on a frame whose motion
#: noise widened, which doubles the set, 428-491): the particle count is bounded by memory_budget() / this.
BYTES_PER_PARTICLE = 640
#: Most depth units per metre: micrometres (a 16-bit PNG then spans 6.5 cm); beyond it every reading is
#: a fraction of a millimetre and every frame empty.
MAX_DEPTH_SCALE = 1e6
#: Seeds are 32-bit, as the summary files and numpy's SeedSequence take them.
MAX_SEED = 2**32 - 1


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
