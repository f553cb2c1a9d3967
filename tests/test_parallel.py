import itertools
import threading

import numpy as np
import pytest

from rgbd_mcl.errors import ConfigError, WorkerError
from rgbd_mcl.mcl._random import stream_key
from rgbd_mcl.mcl.executor import CHUNK
from rgbd_mcl.mcl.resampling import jitter_call
from rgbd_mcl.parallel import STRATEGY_NAMES, KernelCall, PoolExecutor, make_executor, split


def test_split_covers_the_range_evenly():
    assert split(0, 10, 3) == [(0, 4), (4, 7), (7, 10)]
    assert split(5, 7, 4) == [(5, 6), (6, 7), (7, 7), (7, 7)]
    with pytest.raises(ConfigError):
        split(0, 4, 0)


@pytest.mark.parametrize("strategy", STRATEGY_NAMES)
@pytest.mark.parametrize("threads", [1, 2, 3, 4])
@pytest.mark.parametrize("n", [1001, 3 * CHUNK + 7], ids=["one-chunk", "chunked"])
def test_every_strategy_and_thread_count_gives_identical_results(strategy, threads, n):
    reference = np.zeros((3, n))
    uncut = jitter_call(reference, np.array([0.1, 0.2, 0.3]), stream_key(1))
    uncut.kernel(*uncut.args, 10, n)  # one compiled call over the whole range
    states = np.zeros((3, n))
    with make_executor(strategy, threads) as executor:
        executor.run(jitter_call(states, np.array([0.1, 0.2, 0.3]), stream_key(1)), 10, n)
    np.testing.assert_array_equal(states, reference)


@pytest.mark.parametrize("chunk", [CHUNK, 7])
@pytest.mark.parametrize("strategy", ["serial", "create-join", "pool"])
def test_a_kernel_gets_at_most_a_chunk_of_particles_per_call(strategy, chunk):
    """Between two calls the thread is back in Python, where a signal is handled; a call's own chunk (a
    costly correction's) cuts finer."""
    ranges, lock = [], threading.Lock()

    def kernel(start, end):
        with lock:
            ranges.append((start, end))

    with make_executor(strategy, 2) as executor:
        executor.run(KernelCall(kernel, (), chunk=chunk), 5, 5 * chunk + 3)
    ranges.sort()
    assert max(e - s for s, e in ranges) <= chunk
    assert ranges[0][0] == 5 and ranges[-1][1] == 5 * chunk + 3  # and they tile the range:
    assert all(a[1] == b[0] for a, b in itertools.pairwise(ranges))


def test_a_pool_interrupted_mid_phase_stops_within_a_chunk(ctrl_c):
    """Ctrl-C while the workers are busy: run() raises, and the workers leave the ranges not yet begun."""
    import os
    import signal
    import time

    ran = []

    def kernel(start, end):
        time.sleep(0.02)
        ran.append(start)

    timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT))
    pool = PoolExecutor(2, cores=2)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        pool.run(KernelCall(kernel, ()), 0, 100 * CHUNK)
    time.sleep(0.1)
    assert 0 < len(ran) < 50, len(ran)  # 100 ranges of one chunk, about 20 begun before the signal


def test_a_pool_phase_ends_with_its_ranges_not_with_the_workers_wake_ups():
    """A worker asleep that does not wake (here its semaphore is swapped for one nobody waits on): the
    caller runs every range itself and returns; a pool that waited for each worker to report would hang."""
    import time

    ran: list[tuple[int, int]] = []

    def kernel(start, end):
        ran.append((start, threading.get_ident()))

    pool = PoolExecutor(2, cores=2)
    state = pool._state
    deadline = time.monotonic() + 10.0
    while not state.asleep[1] and time.monotonic() < deadline:  # its spinning over, it sleeps on start[0]
        time.sleep(0.01)
    time.sleep(0.05)  # past its last look at the epoch, blocked on the semaphore swapped out below
    sleeping_on, state.start[0] = state.start[0], threading.Semaphore(0)
    try:
        runner = threading.Thread(target=pool.run, args=(KernelCall(kernel, ()), 0, 10), daemon=True)
        runner.start()
        runner.join(timeout=10.0)
        assert not runner.is_alive(), "the phase waited for a worker that never woke"
        assert sorted(start for start, _ in ran) == [0, 5] and {ident for _, ident in ran} == {runner.ident}
    finally:
        sleeping_on.release()
        pool.close()


def _fail_on_second_range(states, start, end):
    if start > 0:
        raise ValueError(f"bad range {start}")
    states[start:end] = 1.0


@pytest.mark.parametrize("strategy", ["create-join", "pool"])
def test_worker_exception_reaches_the_caller_with_its_cause(strategy):
    with make_executor(strategy, 2) as executor:
        with pytest.raises(WorkerError, match=r"worker \d failed: ValueError") as info:
            executor.run(KernelCall(_fail_on_second_range, (np.zeros(10),)), 0, 10)
        assert isinstance(info.value.__cause__, ValueError)
        assert info.value.__cause__.__traceback__ is not None
        if strategy == "pool":  # the pool still works after a failed task
            out = np.zeros((3, 10))
            executor.run(jitter_call(out, np.ones(3), stream_key(0)), 0, 10)
            assert (out != 0).all()


def test_pool_above_the_core_count_runs_cores_kernels_at_once_and_shares_the_ranges():
    """5 threads on 2 "cores": 6 ranges, never more than 2 kernels at once; while one kernel sleeps, the
    other core's turns run every other range."""
    import time

    ran: dict[int, int] = {}
    running, peak, lock = [0], [0], threading.Lock()

    def kernel(start, end):
        with lock:
            running[0] += 1
            peak[0] = max(peak[0], running[0])
        time.sleep(0.5 if start == 0 else 0.01)
        ran[start] = threading.get_ident()
        with lock:
            running[0] -= 1

    with PoolExecutor(5, cores=2) as pool:
        assert pool.range_count == 6
        pool.run(KernelCall(kernel, ()), 0, 6)
    assert sorted(ran) == list(range(6)) and peak[0] == 2
    assert [start for start, ident in ran.items() if ident == ran[0]] == [0]
    assert PoolExecutor(3, cores=4).range_count == 3
    with pytest.raises(ConfigError, match="cores"):
        PoolExecutor(2, cores=0)


def test_pool_threads_stop_on_close_and_context_exit():
    before = threading.active_count()
    pool = PoolExecutor(3)
    assert threading.active_count() == before + 2  # the caller is the pool's first thread
    pool.close()
    pool.close()
    assert threading.active_count() == before
    with pytest.raises(ConfigError, match="closed"):
        pool.run(KernelCall(_fail_on_second_range, (np.zeros(4),)), 0, 2)
    with PoolExecutor(2):
        assert threading.active_count() == before + 1
    assert threading.active_count() == before


def test_pool_threads_stop_when_the_pool_is_collected():
    import gc

    before = threading.active_count()
    PoolExecutor(2)
    gc.collect()
    assert threading.active_count() == before


def test_create_join_leaves_no_threads_behind():
    before = threading.active_count()
    states = np.zeros((3, 64))
    executor = make_executor("create-join", 4)
    call = jitter_call(states, np.array([0.1, 0.1, 0.1]), stream_key(0))
    for _ in range(10_000):
        executor.run(call, 0, 64)
    assert threading.active_count() == before


PRANGE_CHILD = """
import numpy as np
from rgbd_mcl.mcl._random import stream_key
from rgbd_mcl.mcl.resampling import jitter_call
from rgbd_mcl.parallel import _prange_runner, make_executor

call = jitter_call(np.zeros((3, 100)), np.ones(3), stream_key(0))
with make_executor("prange", 2) as executor:
    executor.run(call, 0, 100)
stats = _prange_runner(call.kernel, call.args).stats
print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
"""


def test_the_prange_runner_is_compiled_once_and_then_loaded_from_the_disk_cache(tmp_path):
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["RGBD_MCL_CACHE"] = str(tmp_path)

    def hits_and_misses() -> list[int]:
        done = subprocess.run([sys.executable, "-c", PRANGE_CHILD], env=env, capture_output=True, text=True,
                              check=True, timeout=600)
        return [int(w) for w in done.stdout.split()]

    assert hits_and_misses() == [0, 1]  # a fresh cache: compiled
    assert hits_and_misses() == [1, 0]  # the next process: loaded, not compiled again
