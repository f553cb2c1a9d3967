"""Execution strategies (paper sec. IV): how each phase's particles are spread over threads.

Every phase hands the executor a ``KernelCall``: a compiled ``nogil`` kernel and its arguments, run as
``kernel(*args, start, end)`` on contiguous particle ranges. A kernel touches only its own range, so
any split gives bit-identical results, and Python threads truly run in parallel inside it.

- ``serial``: the calling thread does everything (the reference).
- ``create-join``: T threads created and joined in every phase of every iteration (the paper's first
  listing).
- ``pool``: the calling thread and T - 1 persistent threads, each woken by its own start semaphore (the
  paper's second listing, whose caller sleeps while T workers run and waits for each to report). Here
  the caller takes ranges too, and a phase is over when its ranges are: whoever ends the last one
  posts it, so the caller waits only for ranges still running, never for a worker's wake-up (a worker
  that wakes late finds its phase done). A waiting thread first spins a while without the GIL (the
  phases of one iteration follow each other within it), then sleeps on its semaphore: on this
  project's machine a thread woken from a semaphore starts 50-100 us late, longer than a 200-particle
  prediction. Unlike the paper's scheme it cannot hang when a worker fails: the failed range still
  counts as ended, its exception reaches the caller, and the caller notices dead threads.
  With more threads than cores, compute-bound threads only take turns on the cores and an equal split
  leaves the last turn half idle (T = 3 on 2 cores: 2/3 of the work on one core), so the workers run
  at most ``cores`` kernels at once (a token semaphore) and take the ranges, cut into a multiple of
  ``cores``, in turn: every core gets the same share whatever T is.
- ``prange``: one numba parallel loop over the ranges (numba's own thread pool).
"""

from __future__ import annotations

import contextlib
import itertools
import os
import sys
import threading
import weakref
from collections.abc import Iterator
from typing import Any

import numba as nb
import numpy as np

from rgbd_mcl._files import replacing
from rgbd_mcl._spin import GRACE, SPINS, wait_until
from rgbd_mcl.errors import ConfigError, WorkerError
from rgbd_mcl.mcl.executor import Executor, ExecutorBase, KernelCall, SerialExecutor


def available_cores() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def balanced_ranges(threads: int, cores: int) -> int:
    """Ranges to cut a phase into: one per thread, or with more threads than cores the next multiple of
    the cores, so that each core runs the same number of ranges."""
    return threads if threads <= cores else cores * -(-threads // cores)


def split(start: int, end: int, parts: int) -> list[tuple[int, int]]:
    """[start, end) cut into ``parts`` contiguous ranges whose sizes differ by at most one."""
    if parts < 1:
        raise ConfigError(f"threads: expected at least 1, got {parts}")
    base, extra = divmod(max(end - start, 0), parts)
    bounds = []
    for p in range(parts):
        stop = start + base + (1 if p < extra else 0)
        bounds.append((start, stop))
        start = stop
    return bounds


def _raise_first(errors: list[BaseException | None], strategy: str) -> None:
    for index, error in enumerate(errors):
        if error is not None:
            raise WorkerError(f"{strategy} worker {index} failed: {error!r}") from error


class CreateJoinExecutor(ExecutorBase):
    """New threads for every phase of every iteration, joined before the phase returns."""

    name = "create-join"

    def run(self, call: KernelCall, start: int, end: int) -> None:
        ranges = split(start, end, self.threads)
        errors: list[BaseException | None] = [None] * len(ranges)

        def work(slot: int, s: int, e: int) -> None:
            try:
                call(s, e)
            except BaseException as error:  # noqa: BLE001 - handed to the caller below
                errors[slot] = error

        # daemons: after a Ctrl-C the process does not wait for the rest of their ranges
        threads = [threading.Thread(target=work, args=(i, s, e), name=f"rgbd-mcl-cj-{i}", daemon=True)
                   for i, (s, e) in enumerate(ranges)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        _raise_first(errors, self.name)


class _Phase:
    """One ``run``: the call, its ranges, the next one to take and how many are done. A thread holds the
    phase it takes ranges of, so a worker that wakes after its phase ended finds no range left in it, and
    never one of the next phase's with this one's call."""

    def __init__(self, number: int, call: KernelCall, ranges: list[tuple[int, int]]) -> None:
        self.number = number  # the pool's epoch while it runs
        self.call = call
        self.ranges = ranges
        self.next_range: Iterator[int] = iter(range(len(ranges)))  # next() on it is atomic under the GIL
        self.done = itertools.count(1)  # next() after each range ends: how many have
        self.errors: list[tuple[int, BaseException]] = []  # (thread slot, error); slot 0 the caller


class _PoolState:
    """What the caller shares with the pool's workers; the workers hold this, not the executor, so an
    executor nobody references is collected and its finaliser stops the threads."""

    def __init__(self, threads: int, cores: int) -> None:
        self.start = [threading.Semaphore(0) for _ in range(threads - 1)]  # the caller is the first thread
        self.epoch = np.zeros(1, np.int64)  # phases posted so far; only the caller writes it
        # the last phase a worker ended, posted without the GIL as it starts waiting again (rgbd_mcl._spin);
        # the caller spins on it, then takes ``finished``, which the thread ending a phase releases
        self.over = np.zeros(1, np.int64)
        self.finished = threading.Semaphore(0)  # one release and one acquire per phase
        self.asleep = np.zeros(threads, np.int64)  # per worker slot: 1 while it waits on its semaphore
        # more threads than cores take turns on them: a spinning one would hold a core another needs
        self.spins = SPINS if threads <= cores else 0
        self.stop = threading.Event()
        self.phase: _Phase | None = None
        # kernels running at once, a bound only with more threads than cores
        self.slots = threading.Semaphore(cores) if threads > cores else contextlib.nullcontext()


def _take_ranges(state: _PoolState, phase: _Phase, slot: int) -> bool:
    """Run the phase's ranges not yet taken, one at a time, until none is left, the pool closes or a
    range fails (its error kept in the phase for the caller, then raised). The thread that ends the
    last range releases ``finished``, after any error is kept, and returns True: it then posts the
    phase's number to ``over``, which the waiting caller spins on."""
    ended = False
    while not state.stop.is_set():  # closed (Ctrl-C): the ranges left are not needed
        with state.slots:
            r = next(phase.next_range, None)
            if r is None:
                break
            try:
                phase.call(*phase.ranges[r])
            except BaseException as error:
                phase.errors.append((slot, error))
                raise
            finally:
                if next(phase.done) == len(phase.ranges):
                    state.finished.release()
                    ended = True
    return ended


def _pool_worker(state: _PoolState, slot: int) -> None:
    """Wait for the next phase, spinning first and then on the semaphore; take its ranges; again. The
    caller posts a phase by moving ``epoch`` and wakes the workers ``asleep``: a worker marks itself
    asleep before it looks at ``epoch`` a last time, so one of the two always sees the other (both under
    the GIL)."""
    seen, ended = 0, 0  # ended: the number of a phase this worker ended, to post as it starts waiting
    while True:
        now = int(wait_until(state.epoch, seen + 1, state.spins, GRACE, state.over, ended))
        ended = 0
        if now == seen:
            state.asleep[slot] = 1
            if state.epoch[0] == seen and not state.stop.is_set():
                state.start[slot - 1].acquire()
            state.asleep[slot] = 0
            now = int(state.epoch[0])
        if state.stop.is_set():
            return
        if now == seen:  # woken for a phase it already ran
            continue
        seen = now
        phase = state.phase
        if phase is not None:
            try:
                ended = phase.number if _take_ranges(state, phase, slot) else 0
            except BaseException:  # noqa: BLE001, S110 - kept in the phase, raised by the caller in run()
                pass


def _pool_shutdown(state: _PoolState, workers: list[threading.Thread]) -> None:
    state.stop.set()
    state.epoch[0] += 1  # ends the spinning
    for sem in state.start:
        sem.release()
    for w in workers:
        if w is not threading.current_thread():
            w.join(timeout=5.0)


class PoolExecutor(ExecutorBase):
    """The caller and T - 1 persistent workers, spinning between phases and then woken by one start
    semaphore each. A phase is over when its ranges are, whichever threads ran them: the caller takes
    ranges too and waits only for ranges still running; a worker that wakes after the caller ran them
    all finds nothing to do, and nobody waits for it.

    ``cores`` (default: the CPUs this process may use) caps the kernels running at once. With T <= cores
    the phase is the paper's split, one range per thread.
    """

    name = "pool"
    #: How often (seconds) a waiting caller checks that no worker died without reporting.
    poll_s = 0.5

    def __init__(self, threads: int = 1, cores: int | None = None) -> None:
        super().__init__(threads)
        cores = available_cores() if cores is None else cores
        if cores < 1:
            raise ConfigError(f"cores: expected at least 1, got {cores}")
        self.cores = cores
        self.range_count = balanced_ranges(threads, cores)
        self._state = _PoolState(threads, cores)
        self._workers = [
            threading.Thread(target=_pool_worker, args=(self._state, i), name=f"rgbd-mcl-pool-{i}", daemon=True)
            for i in range(1, threads)
        ]
        for w in self._workers:
            w.start()
        # Stops the workers on close(), when the executor is collected, and at interpreter exit.
        self._finalizer = weakref.finalize(self, _pool_shutdown, self._state, self._workers)

    def run(self, call: KernelCall, start: int, end: int) -> None:
        if not self._finalizer.alive:
            raise ConfigError("pool: the executor is closed")
        state = self._state
        # a multiple of range_count ranges of at most call.chunk particles: a closing pool waits for one
        pieces = self.range_count * max(1, -(-(end - start) // (call.chunk * self.range_count)))
        phase = _Phase(int(state.epoch[0]) + 1, call, split(start, end, pieces))
        state.phase = phase
        state.epoch[0] = phase.number
        for slot, sem in enumerate(state.start, 1):
            if state.asleep[slot]:
                sem.release()
        try:
            try:
                ended = _take_ranges(state, phase, 0)
            except Exception:  # noqa: BLE001 - kept in the phase: reported as a worker's is, below
                ended = False
            if not ended:  # ranges still running, whose threads need the GIL to end them
                wait_until(state.over, phase.number, state.spins, 0, state.over, 0)
            while not state.finished.acquire(timeout=self.poll_s):
                if state.stop.is_set():
                    raise WorkerError("pool: closed while a phase ran; its ranges are not all done")
                if not all(w.is_alive() for w in self._workers):
                    raise WorkerError("pool: a worker thread died without reporting; the pool is closed")
        except BaseException:
            # Ctrl-C or a dead worker: a range may still run, so the pool cannot be reused.
            self.close()
            raise
        state.phase = None  # the call's arrays are the caller's again; a worker waking now skips it
        if phase.errors:
            slot, error = min(phase.errors, key=lambda e: e[0])
            raise WorkerError(f"{self.name} worker {slot} failed: {error!r}") from error

    def close(self) -> None:
        """Stop and join the workers; safe to call twice."""
        self._finalizer()


_PRANGE_RUNNERS: dict[Any, Any] = {}


def _prange_runner(kernel: Any, args: tuple[Any, ...]) -> Any:
    """A numba parallel loop calling ``kernel(*args, start, end)`` once per range.

    numba's parallel loops cannot take a NamedTuple (an index's kernel arrays) as an argument, so the
    runner takes every field as an argument of its own and rebuilds the NamedTuple inside the loop. Its
    source is generated once per kernel and argument layout and written as a module under the package's
    cache (keyed on the kernels' sources), so that numba caches it on disk like every other kernel: built
    in memory, it compiled again in every process (about 7 s). It still is where the cache cannot be
    written or the kernel is not importable by name (one defined in a function).
    """
    layout = tuple(type(a) if _is_namedtuple(a) else None for a in args)
    if (kernel, layout) not in _PRANGE_RUNNERS:
        params, exprs, names = [], [], {"kernel": kernel}
        for i, cls in enumerate(layout):
            if cls is None:
                params.append(f"a{i}")
                exprs.append(f"a{i}")
            else:
                fields = [f"a{i}_{j}" for j in range(len(cls._fields))]
                params += fields
                names[f"T{i}"] = cls
                exprs.append(f"T{i}({', '.join(fields)})")
        body = ("@numba.njit(parallel=True, nogil=True, cache=True)\n"
                f"def run({', '.join(params)}, bounds):\n"
                f"    for c in numba.prange(bounds.shape[0]):\n"
                f"        kernel({', '.join(exprs)}, bounds[c, 0], bounds[c, 1])\n")
        _PRANGE_RUNNERS[kernel, layout] = _runner_module(body, names).run
    return _PRANGE_RUNNERS[kernel, layout]


def _importable(obj: Any) -> bool:
    module = sys.modules.get(getattr(obj, "__module__", ""))
    return module is not None and getattr(module, obj.__name__, None) is obj


def _runner_module(body: str, names: dict[str, Any]) -> Any:
    """The module of ``body`` using ``names``: a file under the cache importing them, written once
    (numba's cache holds while the file's timestamp does), else executed in memory without a cache."""
    import hashlib
    import importlib.util
    import types

    from rgbd_mcl._cache import cache_root, kernel_source_hash

    imports = [f"from {obj.__module__} import {obj.__name__} as {alias}" for alias, obj in names.items()]
    source = "\n".join(["import numba", *imports]) + "\n\n\n" + body
    name = "prange_" + hashlib.sha1(source.encode()).hexdigest()[:16]
    path = cache_root() / "prange" / kernel_source_hash() / f"{name}.py"
    if all(_importable(obj) for obj in names.values()):
        try:
            if not path.is_file() or path.read_text() != source:
                with replacing(path) as tmp:
                    tmp.write_text(source)
            spec = importlib.util.spec_from_file_location(f"rgbd_mcl_{name}", path)
            if spec is not None and spec.loader is not None:
                module = importlib.util.module_from_spec(spec)
                sys.modules[spec.name] = module  # numba looks a cached function's module up there
                spec.loader.exec_module(module)
                return module
        except OSError:
            pass
    module = types.ModuleType(name)
    module.__dict__.update(names, numba=nb)
    exec(body.replace("cache=True", "cache=False"), module.__dict__)  # noqa: S102 - built above from argument positions
    return module


def _is_namedtuple(value: Any) -> bool:
    return isinstance(value, tuple) and hasattr(value, "_fields")


def _flat_args(args: tuple[Any, ...]) -> list[Any]:
    flat: list[Any] = []
    for a in args:
        flat.extend(a if _is_namedtuple(a) else (a,))
    return flat


class PrangeExecutor(ExecutorBase):
    """The ranges as iterations of one numba ``prange`` loop on numba's own threads."""

    name = "prange"

    def run(self, call: KernelCall, start: int, end: int) -> None:
        # numba's pool has NUMBA_NUM_THREADS threads (the core count by default); asking for more threads
        # cuts a multiple of that many ranges, as the pool does, so that its threads get equal shares.
        running = min(self.threads, int(nb.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
        ranges = balanced_ranges(self.threads, running)
        runner, flat = _prange_runner(call.kernel, call.args), _flat_args(call.args)
        previous = nb.get_num_threads()
        nb.set_num_threads(running)
        try:
            # one parallel loop per call.chunk particles a range, so that a signal is handled between two
            for s in range(start, end, call.chunk * ranges):
                e = min(s + call.chunk * ranges, end)
                runner(*flat, np.array(split(s, e, ranges), dtype=np.int64))
        finally:
            nb.set_num_threads(previous)


STRATEGIES: dict[str, type[ExecutorBase]] = {
    "serial": SerialExecutor,
    "create-join": CreateJoinExecutor,
    "pool": PoolExecutor,
    "prange": PrangeExecutor,
}
STRATEGY_NAMES = tuple(STRATEGIES)
#: Strategies that put the correction on an accelerator (rgbd_mcl.gpu); imported only when chosen, and
#: kept out of STRATEGY_NAMES, the CPU strategies that the thread-scaling studies and tests sweep.
DEVICE_STRATEGY_NAMES = ("cuda",)


def make_executor(strategy: str, threads: int = 1) -> Executor:
    if strategy == "cuda":
        from rgbd_mcl.gpu import CudaExecutor  # lazy: numba.cuda only for this strategy

        cpu: Executor = PoolExecutor(threads) if threads > 1 else SerialExecutor()
        try:
            return CudaExecutor(cpu)
        except BaseException:
            cpu.close()  # no GPU: the pool's threads must not outlive the refusal
            raise
    if strategy not in STRATEGIES:
        raise ConfigError(f"strategy: expected one of {', '.join(STRATEGY_NAMES + DEVICE_STRATEGY_NAMES)}, "
                          f"got {strategy!r}")
    return STRATEGIES[strategy](threads)  # type: ignore[return-value]
