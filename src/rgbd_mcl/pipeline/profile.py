"""Where a run's time goes, stage by stage, and frames decoded while the filter works.

A recording's frames are PNG pairs (or bag messages) that take about as long to decode as the filter
takes to localize them. ``prefetched`` decodes the next few frames on a thread of its own while the loop
runs the filter on the current one (PNG decoding and the compiled kernels both release the GIL), in
order, so a run's results do not change. ``StageProfile`` collects per-frame milliseconds of the stages
that are not the filter's own phases: decoding (on the prefetching thread: overlapped, not added to the
loop's time), the loop's wait for the next frame (what decoding still costs it), and writing the outputs.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")

#: Stages of a run's profile, in the order a frame goes through them (the filter's phases between sample
#: and write: rgbd_mcl.mcl.filter.PHASES).
STAGES = ("decode", "wait", "sample", "predict", "correct", "estimate", "resample", "write")


@dataclass
class StageProfile:
    """Per-frame milliseconds of decode (the prefetching thread's), wait and write (pipeline.run's); the
    other stages come from the records."""

    decode: list[float] = field(default_factory=list)
    wait: list[float] = field(default_factory=list)
    write: list[float] = field(default_factory=list)

    def medians(self, records: Any) -> dict[str, float]:
        """Median milliseconds per frame of every stage that was measured (``records``: the run's)."""
        per_frame = {"decode": self.decode, "wait": self.wait, "write": self.write}
        for stage in STAGES:
            if stage not in per_frame:
                per_frame[stage] = [r.timings_ms[stage] for r in records if stage in r.timings_ms]
        return {s: float(np.median(per_frame[s])) for s in STAGES if per_frame[s]}


_DONE = object()


class _Failure:
    def __init__(self, error: BaseException) -> None:
        self.error = error


def prefetched(items: Iterator[T], profile: StageProfile | None = None, depth: int = 3) -> Generator[T, None, None]:
    """``items`` in order, produced up to ``depth`` ahead on a daemon thread; an error the producer meets
    is raised here, at the item it stopped at. Closing the iterator (or an error in the loop) stops the
    thread at its next item. ``profile.decode`` gets each item's production time (the loop's wait for
    them is pipeline.run's to measure)."""
    buffer: queue.Queue[Any] = queue.Queue(maxsize=max(1, depth))
    stop = threading.Event()

    def offer(item: Any) -> bool:
        while not stop.is_set():
            try:
                buffer.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            while not stop.is_set():
                t0 = time.perf_counter()
                item = next(items, _DONE)
                if item is not _DONE and profile is not None:
                    profile.decode.append((time.perf_counter() - t0) * 1e3)
                if not offer(item) or item is _DONE:
                    return
        except BaseException as e:  # noqa: BLE001 - handed to the consumer, raised where the item was due
            offer(_Failure(e))

    thread = threading.Thread(target=produce, name="rgbd-mcl-prefetch", daemon=True)
    thread.start()
    try:
        while True:
            item = buffer.get()
            if item is _DONE:
                return
            if isinstance(item, _Failure):
                raise item.error
            yield item
    finally:
        stop.set()
        thread.join(timeout=5.0)
