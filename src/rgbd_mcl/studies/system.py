"""What the machine does around a timed run: OS thread counts, context switches, other processes' CPU
share, the PID limit. Linux /proc where available; None elsewhere."""

from __future__ import annotations

import os
import time
from pathlib import Path


def os_thread_count() -> int | None:
    """Threads of this process as the OS counts them (numba's own pool included); None off Linux."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Threads:"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def pid_max() -> int | None:
    """The kernel's PID limit, which thread ids share (the paper's create/join concern)."""
    try:
        return int(Path("/proc/sys/kernel/pid_max").read_text())
    except (OSError, ValueError):
        return None


def ctx_switches() -> tuple[int, int]:
    try:
        import resource
    except ImportError:  # not on this platform
        return 0, 0
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_nvcsw, u.ru_nivcsw


def cpu_seconds() -> tuple[float, float] | None:
    """(CPU seconds the whole machine has been busy, this process's CPU seconds); None off Linux."""
    try:
        ticks = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
        hz = os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError):
        return None
    t = os.times()
    return (sum(ticks) - ticks[3] - ticks[4]) / hz, t.user + t.system  # all but idle and iowait


def others_cpu_share(before: tuple[float, float] | None, after: tuple[float, float] | None,
                     wall_s: float) -> float | None:
    """Share of the machine's CPUs that other processes kept busy between two cpu_seconds() reads:
    what a thread-scaling figure must be read against on a shared machine (steal time counts)."""
    if before is None or after is None or wall_s <= 0:
        return None
    others = (after[0] - before[0]) - (after[1] - before[1])
    return float(min(max(others / (wall_s * (os.cpu_count() or 1)), 0.0), 1.0))


def settled_os_threads(before: int | None, wait_s: float = 1.0) -> int | None:
    """The OS thread count, given up to ``wait_s`` to fall back to ``before``: a joined thread may take a
    moment to leave the kernel's list."""
    deadline = time.perf_counter() + wait_s
    count = os_thread_count()
    while before is not None and count is not None and count > before and time.perf_counter() < deadline:
        time.sleep(0.01)
        count = os_thread_count()
    return count
