"""What the node keeps between callbacks, without ROS: odometry looked up at an image's stamp, depth and
colour images paired by stamp, and nav2_amcl's update gate."""

from __future__ import annotations

import bisect
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

from rgbd_mcl import rosmsg
from rgbd_mcl._types import F64
from rgbd_mcl.geometry import invert, planar_from_matrix
from rgbd_mcl.trajectory import POSE_TOLERANCE_S, poses_at

_T = TypeVar("_T")

#: A sample this much older than the newest (seconds) means time jumped back: /tf arrives out of order by
#: milliseconds, a restarted replay by its length.
JUMP_BACK_S = 1.0


def wait_for(lookup: Callable[[], _T | None], deadline: Callable[[], float], stop: threading.Event) -> _T | None:
    """``lookup()`` once it is not None, polling until ``deadline()`` (a time.perf_counter, asked again at
    each poll: it may move) or ``stop``; then whatever it gives."""
    while True:
        value = lookup()
        if value is not None or stop.is_set() or time.perf_counter() > deadline():
            return value
        time.sleep(0.002)


class PoseTrack:
    """Time-stamped poses (T_odom_base), looked up at a frame's stamp by rgbd_mcl.trajectory.poses_at's
    policy, with one difference that a live stream needs: a stamp newer than every sample waits for the
    next one (None) instead of taking the newest pose."""

    def __init__(self, keep: int = 2000) -> None:
        self._t: list[float] = []
        self._T: list[F64] = []
        self._keep = keep
        self._lock = threading.Lock()
        #: when the newest sample arrived (time.perf_counter), None before the first
        self.arrived: float | None = None

    def add(self, t: float, T: F64) -> float | None:
        """File a sample; a stamp more than JUMP_BACK_S older than the newest is time that jumped back (a
        replay restarted, or a stamp from the future before it): the history is cleared first, else the
        newer samples would hold the track's places and every new one would be dropped as the oldest.
        Returns how far time jumped back, or None."""
        with self._lock:
            self.arrived = time.perf_counter()
            back = self._t[-1] - t if self._t and self._t[-1] - t > JUMP_BACK_S else None
            if back is not None:
                self._t.clear()
                self._T.clear()
            i = bisect.bisect_left(self._t, t)
            if i < len(self._t) and self._t[i] == t:
                self._T[i] = T
                return back
            self._t.insert(i, t)
            self._T.insert(i, T)
            if len(self._t) > self._keep:
                del self._t[0], self._T[0]
        return back

    def wait_at(self, t: float, wait_s: float, since: float, stop: threading.Event) -> F64 | None:
        """at(t), waiting while odometry keeps coming: until ``wait_s`` after the newest sample arrived (after
        ``since``, a time.perf_counter, before the first), or ``stop``. A stream that stopped keeps no frame
        waiting, where a wait counted from each frame would hold a queue of them wait_s each."""
        return wait_for(lambda: self.at(t), lambda: (self.arrived or since) + wait_s, stop)

    def at(self, t: float) -> F64 | None:
        """T at ``t``, or None while no sample at or after ``t`` has arrived, or where ``t`` lies in a gap
        or more than the tolerance before every sample."""
        with self._lock:
            i = bisect.bisect_left(self._t, t - 1e-9)
            if i >= len(self._t):
                return None
            lo = max(i - 1, 0)
            times, poses = np.array(self._t[lo : i + 1]), np.stack(self._T[lo : i + 1])
        T = poses_at(times, poses, np.array([t]), POSE_TOLERANCE_S)[0]
        return None if np.isnan(T).any() else T


class FramePairs:
    """Depth and colour images paired by stamp; only the newest pair waits for the worker (or every
    pair, in order, with ``keep_all``)."""

    def __init__(self, tolerance: float, keep_all: bool = False) -> None:
        self.tolerance = tolerance
        self.depth: deque[tuple[float, Any, float]] = deque(maxlen=8)
        self.rgb: deque[tuple[float, Any, float]] = deque(maxlen=8)
        self.pending: deque[tuple[float, Any, Any, float]] = deque(maxlen=None if keep_all else 1)
        self.cond = threading.Condition()
        self.superseded = 0
        self.made = 0

    def add(self, which: str, msg: Any) -> None:
        arrived = time.perf_counter()
        stamp = rosmsg.stamp_seconds(msg.header.stamp)
        with self.cond:
            mine, other = (self.depth, self.rgb) if which == "depth" else (self.rgb, self.depth)
            match = min(other, key=lambda e: abs(e[0] - stamp), default=None)
            if match is None or abs(match[0] - stamp) > self.tolerance:
                mine.append((stamp, msg, arrived))
                return
            other.remove(match)
            depth, rgb = (msg, match[1]) if which == "depth" else (match[1], msg)
            if len(self.pending) == self.pending.maxlen:
                self.superseded += 1  # the worker fell behind: the older pair is dropped
            self.made += 1
            self.pending.append((rosmsg.stamp_seconds(depth.header.stamp), depth, rgb, arrived))
            self.cond.notify()

    def take(self, timeout: float) -> tuple[float, Any, Any, float] | None:
        with self.cond:
            if not self.pending:
                self.cond.wait(timeout)
            return self.pending.popleft() if self.pending else None


def moved_enough(T_from: F64, T_to: F64, min_d: float, min_a: float) -> bool:
    """nav2_amcl's update gate: the base moved at least ``min_d`` metres or turned ``min_a`` radians."""
    dx, dy, dyaw = planar_from_matrix(invert(T_from) @ T_to)
    return bool(np.hypot(dx, dy) >= min_d or abs(dyaw) >= min_a)
