"""How the filter hands a phase to an execution strategy: a ``KernelCall`` over a particle range.

The core defines the protocol and the serial reference; the threaded strategies (create-join, pool,
prange) live in rgbd_mcl.parallel, so the filter itself never starts a thread.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol, Self

from rgbd_mcl.errors import ConfigError

#: Most particles one compiled call takes. Between two calls the thread is back in Python, where a
#: signal is handled: a range of millions of particles in one call would leave SIGTERM waiting for the
#: whole phase (minutes). 4,096 particles x 300 points are 0.1-0.4 s of correction on one core (measured,
#: three million particles spread over the simulated apartment); a costlier correction cuts fewer
#: (rgbd_mcl.mcl.likelihood.likelihood_call).
CHUNK = 1 << 12


class KernelCall(NamedTuple):
    """``kernel(*args, start, end)`` processes particles [start, end); ``phase`` names the filter phase
    (predict, correct, resample) for executors that time them. Every kernel gives the same result however
    its range is cut (the executors' contract), so a call runs in pieces of at most ``chunk`` particles."""

    kernel: Any
    args: tuple[Any, ...]
    phase: str = ""
    chunk: int = CHUNK

    def __call__(self, start: int, end: int) -> None:
        for s in range(start, end, self.chunk):
            self.kernel(*self.args, s, min(s + self.chunk, end))


class Executor(Protocol):
    name: str
    threads: int

    def run(self, call: KernelCall, start: int, end: int) -> None:
        """Run ``call`` over [start, end) cut into ranges; return when all are done."""
        ...

    def close(self) -> None: ...

    def __enter__(self) -> Self: ...

    def __exit__(self, *exc: object) -> None: ...


class ExecutorBase:
    """Shared by every strategy: a thread count checked once, close() and the context manager."""

    name = "base"

    def __init__(self, threads: int = 1) -> None:
        if threads < 1:
            raise ConfigError(f"threads: expected at least 1, got {threads}")
        self.threads = threads

    def close(self) -> None:
        pass

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SerialExecutor(ExecutorBase):
    """Everything on the calling thread: the reference every other strategy must match."""

    name = "serial"

    def __init__(self, threads: int = 1) -> None:
        super().__init__(1)

    def run(self, call: KernelCall, start: int, end: int) -> None:
        call(start, end)
