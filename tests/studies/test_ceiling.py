"""The two-process ceiling: its ratio, and the study's records that carry it."""

import numpy as np
import pytest

from rgbd_mcl.studies.ceiling import TWO_PROCESS, throughput_ratio
from tests.studies.test_scaling import study, wall  # noqa: F401 - the module fixture


def test_throughput_ratio_of_known_times():
    alone = [np.array([1.0, 1.0, 9.0]), np.array([1.0])]  # a stray 9 s preemption: medians ignore it
    assert throughput_ratio(alone, [np.array([1.0]), np.array([1.0])]) == pytest.approx(2.0)  # free cores
    assert throughput_ratio(alone, [np.array([2.0]), np.array([2.0])]) == pytest.approx(1.0)  # one core
    assert throughput_ratio(alone, [np.array([1.0]), np.array([4.0])]) == pytest.approx(1.25)  # unfair share


def test_study_measures_the_ceiling_first_and_gives_each_t2_row_its_share(wall):  # noqa: F811
    records = study(wall, strategies=["pool"], threads=[1, 2], particles=[16], ceiling_seconds=0.05)
    assert [r["strategy"] for r in records] == [TWO_PROCESS, "pool", "pool"]
    ceiling = records[0]
    assert ceiling["particles"] == 16 and ceiling["points"] == 40 and ceiling["repeats"] >= 5
    # a ratio of medians over 0.05 s of runs on a shared machine: 2.88 was seen, past the two cores (a bound
    # of 2.5 failed a full suite); a ratio of seconds to milliseconds would give 1000
    assert 0.0 < ceiling["ceiling"] < 10.0 and ceiling["alone_ms"] > 0.0
    one, two = records[1:]
    assert "ceiling_fraction" not in one
    assert two["ceiling_fraction"] == pytest.approx(two["speedup"] / ceiling["ceiling"])
