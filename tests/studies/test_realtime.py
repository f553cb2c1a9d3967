import numpy as np
import pytest

from rgbd_mcl.geometry import camera_mount
from rgbd_mcl.map import build_index
from rgbd_mcl.mcl.deadline import DeadlineController
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.studies.realtime import realtime_study, run_realtime
from tests.builders import steps_towards_wall, wall_map


@pytest.fixture(scope="module")
def wall():
    m = wall_map()
    T_bc = camera_mount(0.8, 15.0)
    return build_index("grid", m, 0.08), T_bc, steps_towards_wall(m, T_bc, n=8)


def make(wall, points=300):
    index, T_bc, steps = wall

    def localizer(seed=0, n=points, deadline=None):
        loc = Localizer(index.point_map, None, T_bc, FilterConfig(particles=32, points=n, seed=seed), index=index,
                        deadline=deadline)
        loc.initialize(steps[0].T_map_base_true)
        return loc

    return localizer


def test_run_realtime_keeps_points_in_the_clamp_and_reports_accuracy(wall):
    steps = wall[2]
    controller = DeadlineController(1000.0, min_points=20, max_points=120)
    result = run_realtime(make(wall)(0, 300, controller), steps)
    assert len(result.records) == len(steps) == len(result.points) == controller.iterations
    assert all(20 <= p <= 120 for p in result.points)
    s = result.summary
    errors = np.array([r.position_error_m for r in result.records])
    assert s["ate_rmse_m"] == pytest.approx(float(np.sqrt(np.mean(errors**2))), rel=1e-9)  # of these records
    assert s["misses"] == controller.misses and s["rate_hz"] == 1000.0
    assert 20 <= s["points_mean"] <= 120


def test_realtime_study_compares_each_rate_with_the_unconstrained_run(wall):
    seen = []
    results = realtime_study(make(wall), wall[2], [30.0, 1000.0], min_points=20, max_points=100, seeds=(0, 1),
                             on_result=seen.append)
    assert [r["mode"] for r in results] == ["unconstrained", "30 Hz", "1000 Hz", "fixed 20 points"]
    assert seen == results
    unc, fixed = results[0], results[-1]
    assert unc["points_min"] == unc["points_max"] == 100 and fixed["points_max"] == 20
    assert set(unc["misses_at"]) == {"30", "1000"}
    for r in results:
        assert len(r["ate_rmse_runs_m"]) == 2 and np.isfinite(r["ate_rmse_m"])
        assert r["iterations"] == 2 * len(wall[2])
    for r in results[1:]:
        assert r["ate_vs_unconstrained"] > 0
    assert {"misses", "miss_rate", "deadline_ms"} <= set(results[1])

