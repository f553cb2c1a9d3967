"""Stage profiles and prefetched frames: the same run, in less time, with each stage's share."""

import threading
import time

import numpy as np
import pytest

from rgbd_mcl.mcl.filter import PHASES, FilterConfig
from rgbd_mcl.pipeline.config import LocalizerConfig
from rgbd_mcl.pipeline.localize import localize
from rgbd_mcl.pipeline.profile import STAGES, StageProfile, prefetched
from tests.builders import FakeRoom, route


def test_prefetched_keeps_the_order_and_times_each_item():
    profile = StageProfile()
    assert list(prefetched(iter(range(20)), profile, depth=2)) == list(range(20))
    assert len(profile.decode) == 20 and all(ms >= 0 for ms in profile.decode)


def test_a_producer_error_is_raised_where_its_item_was_due():
    def items():
        yield from (0, 1)
        raise OSError("frame 2: truncated PNG")

    got: list[int] = []
    with pytest.raises(OSError, match="frame 2: truncated PNG"):
        got.extend(prefetched(items()))  # keeps what came before the error
    assert got == [0, 1]


def test_closing_early_stops_the_thread():
    produced = []

    def endless():
        while True:
            produced.append(len(produced))
            yield produced[-1]

    stream = prefetched(endless(), depth=2)
    assert next(stream) == 0
    stream.close()
    time.sleep(0.3)
    assert not any(t.name == "rgbd-mcl-prefetch" and t.is_alive() for t in threading.enumerate())
    assert len(produced) <= 5  # it stopped at the bounded buffer, not at memory's end


def test_localize_is_the_same_run_with_or_without_prefetching(room_map):
    poses = route(8)
    results = {}
    for prefetch in (0, 3):
        results[prefetch] = localize(FakeRoom(poses, odometry=poses), room_map,
                                     config=LocalizerConfig(FilterConfig(particles=60, points=120, seed=4)),
                                     initial_pose=poses[0], prefetch=prefetch)
    np.testing.assert_array_equal(results[0].trajectory.poses, results[3].trajectory.poses)
    for prefetch, result in results.items():
        stages = result.summary["stage_ms_median"]
        # decode has its own figure only where a thread does it; in the loop it is the wait
        assert list(stages) == [s for s in STAGES if prefetch or s != "decode"]
        assert all(v >= 0 for v in stages.values()) and result.summary["frames_per_s"] > 0


def test_the_filter_reports_its_estimate_apart_from_its_resampling(room_map):
    poses = route(3)
    result = localize(FakeRoom(poses, odometry=poses), room_map, config=LocalizerConfig(FilterConfig(particles=60, points=120)),
                      initial_pose=poses[0])
    assert PHASES == ("predict", "correct", "estimate", "resample")
    for record in result.records:
        assert set(record.timings_ms) == {*PHASES, "sample"}
        assert record.iteration_ms == pytest.approx(sum(record.timings_ms[p] for p in PHASES))


class ThreadRecordingRoom(FakeRoom):
    """A FakeRoom that notes the thread each frame is produced on (a bag's SQLite reader must stay on the
    thread that opened it)."""

    def frames(self):
        self.threads = []
        for frame in super().frames():
            self.threads.append(threading.get_ident())
            yield frame


@pytest.mark.parametrize("prefetch", [0, 3])
def test_every_frame_of_a_run_is_read_on_one_thread(room_map, prefetch):
    poses = route(5)
    dataset = ThreadRecordingRoom(poses, odometry=poses)
    localize(dataset, room_map, config=LocalizerConfig(FilterConfig(particles=40, points=100)), initial_pose=poses[0],
             prefetch=prefetch)
    assert len(dataset.threads) == 5 and len(set(dataset.threads)) == 1
    assert (dataset.threads[0] == threading.get_ident()) == (prefetch == 0)
