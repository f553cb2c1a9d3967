import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import camera_mount
from rgbd_mcl.map import build_index
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.parallel import STRATEGY_NAMES
from rgbd_mcl.pipeline.results import write_json
from rgbd_mcl.studies.scaling import BASELINE, plan_cells, thread_scaling
from tests.builders import steps_towards_wall, wall_map

FIELDS = {"strategy", "threads", "particles", "points", "index", "iterations", "mean_ms", "median_ms", "p95_ms",
          "speedup", "phase_median_ms"}
CELL_FIELDS = FIELDS | {"vs_baseline", "kernel_ms", "overhead_ms", "dispatch_ms", "correct_ns_per_pair",
                        "correct_cpu_ns_per_pair", "threads_started", "threads_started_per_s", "thread_ids",
                        "py_threads_leaked", "os_threads_before", "os_threads_after", "ctx_switches_per_iter",
                        "loadavg_1m", "others_cpu_share", "wall_s"}
ITERATIONS = 3


@pytest.fixture(scope="module")
def wall():
    m = wall_map()
    T_bc = camera_mount(0.8, 15.0)
    steps = steps_towards_wall(m, T_bc, n=6)
    return build_index("grid", m, 0.08), T_bc, steps, steps[0].T_map_base_true


def study(wall, **kwargs):
    index, T_bc, steps, start = wall
    return thread_scaling(index, T_bc, steps, start, FilterConfig(points=40), kwargs.pop("strategies", STRATEGY_NAMES),
                          kwargs.pop("threads", [1, 2]), kwargs.pop("particles", [16]), ITERATIONS, warmup=1,
                          **kwargs)


def test_one_record_per_cell_with_the_documented_fields(wall, tmp_path):
    seen = []
    records = study(wall, baseline_iterations=2, on_record=seen.append)
    cells = plan_cells(STRATEGY_NAMES, [1, 2], [16], baseline=True)
    assert len(records) == len(cells) == 2 + 1 + 3 * 2
    assert seen == records
    assert [(r["strategy"], r["threads"], r["particles"]) for r in records] == [tuple(c) for c in cells]
    for r in records:
        assert FIELDS <= set(r), r["strategy"]
        assert r["p95_ms"] >= r["median_ms"] > 0 and r["mean_ms"] > 0
        if r["strategy"] == BASELINE:
            continue
        assert CELL_FIELDS <= set(r), r["strategy"]
        assert r["vs_baseline"] > 0 and r["iterations"] == ITERATIONS and r["points"] == 40
        assert set(r["phase_median_ms"]) == {"predict", "correct", "estimate", "resample"}
        assert r["py_threads_leaked"] == 0
        assert r["correct_ns_per_pair"] > 0 and r["kernel_ms"] > 0
    by = {(r["strategy"], r["threads"]): r for r in records}
    for r in records:  # the ratios are what they say: against T = 1 of the same strategy, and the baseline
        one = by[r["strategy"], min(t for s, t in by if s == r["strategy"])]
        assert r["speedup"] == pytest.approx(one["median_ms"] / r["median_ms"], rel=1e-12)
        if r["strategy"] != BASELINE:
            assert r["vs_baseline"] == pytest.approx(by[BASELINE, r["threads"]]["median_ms"] / r["median_ms"], rel=1e-12)
    assert by["serial", 1]["speedup"] == 1.0 and by["serial", 1]["thread_ids"] == 1
    # create-join starts T threads in each of the three phases of every iteration; the pool none
    assert by["create-join", 2]["threads_started"] == ITERATIONS * 3 * 2
    assert by["pool", 2]["threads_started"] == 0 and by["pool", 2]["thread_ids"] <= 2
    assert by["prange", 2]["dispatch_ms"] is None  # its ranges run inside numba, out of Python's sight
    path = tmp_path / "threads.json"
    write_json(path, records)
    assert json.loads(path.read_text()) == json.loads(json.dumps(records))


def test_speedup_is_against_the_first_thread_count_of_each_strategy(wall):
    records = study(wall, strategies=["pool"], threads=[2, 1], particles=[8, 16])
    assert [(r["threads"], r["particles"]) for r in records] == [(2, 8), (1, 8), (2, 16), (1, 16)]
    for first, second in (records[:2], records[2:]):
        assert first["speedup"] == 1.0
        assert second["speedup"] == pytest.approx(first["median_ms"] / second["median_ms"])
        assert "vs_baseline" not in second


def test_realtime_mode_adapts_points_within_the_clamp(wall):
    (r,) = study(wall, strategies=["serial"], threads=[1], rate_hz=20.0, min_points=10)
    assert r["rate_hz"] == 20.0 and r["deadline_ms"] == pytest.approx(50.0)
    assert 10 <= r["points_mean"] <= 40
    assert 0 <= r["deadline_misses"] <= ITERATIONS and 0.0 <= r["miss_rate"] <= 1.0
    assert np.isfinite(r["correct_ns_per_pair"])


@pytest.mark.parametrize("kwargs", [{"strategies": ["fork"]}, {"threads": [17]}, {"threads": []}])
def test_bad_cells_are_config_errors(kwargs):
    args = {"strategies": ["pool"], "threads": [1], "particles": [16], **kwargs}
    with pytest.raises(ConfigError):
        plan_cells(**args)


def _record(strategy, threads, median_ms, *, index="grid", particles=200, speedup=1.0, vs_baseline=None):
    rec = {"strategy": strategy, "threads": threads, "median_ms": median_ms, "index": index,
           "particles": particles, "points": 500, "speedup": speedup}
    if vs_baseline is not None:
        rec["vs_baseline"] = vs_baseline
    return rec


def _speed_targets_module():
    """benchmarks/speed_targets.py, loaded from its file (benchmarks/ is scripts, not a package)."""
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "speed_targets.py"
    spec = importlib.util.spec_from_file_location("speed_targets", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_speed_targets_judge_the_records_that_apply():
    speed_targets = _speed_targets_module().speed_targets

    records = [
        _record("scipy-baseline", 1, 300.0), _record("scipy-baseline", 2, 200.0),
        _record("pool", 1, 8.0, vs_baseline=37.5), _record("pool", 2, 4.2, speedup=1.9, vs_baseline=47.6),
        _record("prange", 2, 3.9, speedup=2.05, vs_baseline=51.3), _record("pool", 3, 4.5, speedup=1.78),
        _record("pool", 2, 0.9, index="lookup", speedup=1.8, vs_baseline=15.0),
    ]
    targets = speed_targets(records, cores=2)

    def got(prefix: str):
        (target,) = [t for t in targets if t.name.startswith(prefix)]
        return target

    assert got("exact (grid), 200").met is True and "3.90 ms (grid, prange)" in got("exact (grid), 200").measured
    assert got("approximate (lookup, field), 200").met is True
    # the lookup row's 15x at T = 2 fails the ratio target; T = 1 and the grid rows pass it
    assert got(">= 20x the scipy baseline at the same T").met is False
    assert got("pool speed-up at T = 2 >= 1.85x").met is False  # lookup: 1.8x
    assert got("pool above 2 cores costs <= 5 %").met is False  # 4.5 / 4.2: +7.1 %
    assert "+7.1 %" in got("pool above 2 cores costs <= 5 %").measured
    assert got("approximate, 10,000 x 500, 2 threads >= 30 Hz").met is None
    assert got("pool speed-up at T = 2 >= 90 % of the two-process ceiling").met is None
    assert got(">= 60x the scipy baseline, exact").met is False and got(">= 60x").measured == "51.3x"  # prange
    assert got("approximate (field), 200").met is None  # no field row


def test_speed_targets_judge_the_approximate_indexes_and_the_ceiling_share():
    speed_targets = _speed_targets_module().speed_targets
    records = [
        {"strategy": "two-process", "threads": 2, "particles": 200, "points": 500, "index": "field", "ceiling": 1.9},
        _record("pool", 2, 1.4, index="lookup", speedup=1.8), _record("pool", 2, 0.95, index="field", speedup=1.6),
        _record("pool", 2, 31.0, index="field", particles=10_000, speedup=1.9),
    ]
    records[1]["ceiling_fraction"], records[2]["ceiling_fraction"] = 1.8 / 1.9, 1.6 / 1.9
    targets = speed_targets(records, cores=2)

    def got(prefix: str):
        (target,) = [t for t in targets if t.name.startswith(prefix)]
        return target

    fast = got("approximate (lookup, field), 200")
    assert fast.met is True and "0.95 ms (field, pool)" in fast.measured  # the faster of the two indexes
    assert got("approximate, 10,000 x 500, 2 threads >= 30 Hz").met is True  # 32 Hz
    assert "field, pool" in got("approximate, 10,000 x 500, 2 threads >= 30 Hz").measured
    assert got("approximate, 10,000 x 500, 2 threads >= 60 Hz").met is False
    assert got("approximate (field), 200 x 500, 2 threads <= 0.5 ms").met is False  # 0.95 ms
    share = got("pool speed-up at T = 2 >= 90 % of the two-process ceiling")
    assert share.met is False  # lookup 95 %, field 84 %
    assert "lookup N=200: 95 %" in share.measured and "field N=200: 84 %" in share.measured
