"""The real recording: SUN3D study room (hand-held Xtion), map from one visit, localize the other.

Runs whenever the data sits at ../shared/data/sun3d_studyroom relative to the repository (as in CI) or at
/work/shared/data; never copied into the repository. See the data's README.txt: world +y is up, depth
PNGs are millimetres, and the query ground truth is scored in its map-aligned form
(groundtruth_map_aligned.txt = C @ groundtruth.txt, one rigid C), against which a perfect localizer
scores about 2.5 cm (per-frame ICP spread) and against the raw file about 10 cm.

The odometry is simulated from the aligned reference with a strong drift (15 % scale error, 17 deg/m
about the camera's up axis): dead reckoning alone ends near 18 cm off, so the map has to correct it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rgbd_mcl.datasets import open_dataset
from rgbd_mcl.datasets.odometry import OdometryNoise, simulate_odometry
from rgbd_mcl.evaluation import ate, rpe
from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.likelihood import SensorModel
from rgbd_mcl.mcl.motion import MotionNoise
from rgbd_mcl.pipeline.config import LocalizerConfig
from rgbd_mcl.pipeline.localize import build_map_from_dataset, localize
from rgbd_mcl.trajectory import read_tum

_NAME = "sun3d_studyroom"
_CANDIDATES = (
    Path(__file__).resolve().parents[3] / "shared" / "data" / _NAME,
    Path("/work/shared/data") / _NAME,
)
DATA = next((p for p in _CANDIDATES if (p / "query" / "groundtruth_map_aligned.txt").is_file()), None)

pytestmark = pytest.mark.skipif(
    DATA is None, reason=f"real recording not found at {' or '.join(str(p) for p in _CANDIDATES)}"
)

#: The odometry of the test: strong drift, about the optical frame's up axis (-y).
ODOMETRY_DRIFT = OdometryNoise(
    scale_translation=0.15, drift_rad_per_m=0.3, drift_axis=(0.0, -1.0, 0.0), trans_m_per_m=0.2, rot_rad_per_m=0.1
)
#: Tuned for a hand-held camera: the base is the optical frame, so its z (forward) gets the same
#: noise as x and y, and rotation noise per metre is high (hands turn while walking); the map's own
#: spread is its 2 cm voxels' (map_sigma 1 cm).
HANDHELD = FilterConfig(
    particles=400,
    points=400,
    state="6dof",
    seed=0,
    motion=MotionNoise(trans_per_m=0.2, rot_per_m=0.3),
    sensor=SensorModel(map_sigma=0.01),
)
INIT_SIGMA = (0.02, 0.02, 0.02, 0.01, 0.01, 0.01)  # metres, radians: a start known to a few cm


@pytest.fixture(scope="module")
def studyroom_map() -> ColorPointMap:
    assert DATA is not None
    mapping = open_dataset(DATA / "map", depth_scale=1000.0)
    return build_map_from_dataset(mapping, voxel=0.02, stride=2)


def test_dataset_reads_as_documented() -> None:
    assert DATA is not None
    ds = open_dataset(DATA / "query", depth_scale=1000.0)
    assert len(ds) == 50
    k = ds.intrinsics
    assert (k.fx, k.cx, k.cy, k.width, k.height) == (570.342205, 320.0, 240.0, 640, 480)
    depth = next(iter(ds.frames())).depth
    valid = depth[depth > 0]
    assert 0.8 < np.median(valid) < 4.0 and 0.05 < np.mean(depth == 0) < 0.2  # metres; ~12 % holes


def test_localizes_the_query_visit_within_5_cm(studyroom_map: ColorPointMap, record_property) -> None:
    assert DATA is not None
    aligned = read_tum(DATA / "query" / "groundtruth_map_aligned.txt")
    raw = read_tum(DATA / "query" / "groundtruth.txt")
    query = open_dataset(
        DATA / "query", depth_scale=1000.0, groundtruth=DATA / "query" / "groundtruth_map_aligned.txt"
    )
    odometry = simulate_odometry(aligned, ODOMETRY_DRIFT, seed=0)

    result = localize(
        query,
        studyroom_map,
        config=LocalizerConfig(filter=HANDHELD, index="lookup"),
        odometry=odometry,
        initial_pose=aligned.poses[0],
        init_sigma=INIT_SIGMA,
    )

    vs_aligned = ate(result.trajectory, aligned)
    vs_raw = ate(result.trajectory, raw)
    drift = rpe(result.trajectory, aligned)
    s = result.summary
    figures = {
        "ate_rmse_m": vs_aligned.rmse,
        "ate_max_m": vs_aligned.max,
        "rot_rmse_deg": vs_aligned.rot_rmse_deg,
        "ate_raw_rmse_m": vs_raw.rmse,
        "rpe_trans_rmse_m": drift.trans_rmse,
        "odometry_ate_rmse_m": s["odometry_ate_rmse_m"],
        "iteration_ms_median": s["iteration_ms_median"],
        "first_frame_overlap": s["first_frame_overlap"],
    }
    for key, value in figures.items():
        record_property(key, value)
    print("sun3d studyroom:", ", ".join(f"{k}={v:.4g}" for k, v in figures.items()))

    assert len(result.records) == 50 and s["predict_only_frames"] == 0
    assert s["first_frame_overlap"] > 0.5
    assert vs_aligned.rmse <= 0.05
    assert vs_aligned.rmse == pytest.approx(s["ate_rmse_m"], rel=1e-9)
    assert s["odometry_ate_rmse_m"] > 2 * vs_aligned.rmse  # the map, not the odometry, did the work
    assert vs_aligned.rot_rmse_deg < 3.0
    # the raw ground truth sits ~10 cm off the map (README); a map-following estimate inherits that
    assert 0.05 < vs_raw.rmse < 0.16


def test_the_planar_default_stops_instead_of_a_60_degree_error(studyroom_map: ColorPointMap) -> None:
    """The hand-held camera is the base: held 13-26 deg down in a y-up world, it is no level ground robot,
    with or without --up y; the planar state must say so rather than exit with rotation errors of 60 deg."""
    from rgbd_mcl.errors import ConfigError

    assert DATA is not None
    aligned = read_tum(DATA / "query" / "groundtruth_map_aligned.txt")
    query = open_dataset(
        DATA / "query", depth_scale=1000.0, groundtruth=DATA / "query" / "groundtruth_map_aligned.txt"
    )
    odometry = simulate_odometry(aligned, ODOMETRY_DRIFT, seed=0)
    for up in ("z", "y"):
        with pytest.raises(ConfigError, match="planar state: the start pose is tilted .*--state 6dof"):
            localize(query, studyroom_map, odometry=odometry, initial_pose=aligned.poses[0], up=up)


@pytest.mark.parametrize("seed", [2, 3])  # the calibration behind the defaults ran seeds 0 and 1
def test_defaults_give_an_honest_covariance_on_the_real_recording(studyroom_map: ColorPointMap, seed: int) -> None:
    """The README walkthrough: default filter, odometry simulated with its defaults about the optical up
    axis (1.6 cm ATE). Before the defaults were calibrated (paper resampling, effective_points 30, a
    1.5 cm map sigma) it settled 4.5 cm off with a NEES of 13-16, a covariance several times too narrow;
    now 2.7-3.6 cm with a NEES of 4.5-5.8 over seeds 0-4 (benchmarks/bench_accuracy.py --only sun3d)."""
    assert DATA is not None
    aligned = read_tum(DATA / "query" / "groundtruth_map_aligned.txt")
    query = open_dataset(DATA / "query", depth_scale=1000.0, groundtruth=DATA / "query" / "groundtruth_map_aligned.txt")
    odometry = simulate_odometry(aligned, OdometryNoise(drift_axis=(0.0, -1.0, 0.0)), seed=0)
    config = FilterConfig(state="6dof", particles=400, points=400, seed=seed)
    s = localize(query, studyroom_map, config=LocalizerConfig(filter=config, index="lookup"), odometry=odometry,
                 initial_pose=aligned.poses[0]).summary
    print(f"sun3d defaults seed {seed}: ATE {100 * s['ate_rmse_m']:.2f} cm (odometry "
          f"{100 * s['odometry_ate_rmse_m']:.2f}), NEES {s['nees_mean']:.2f}, 2-sigma {s['covariance_2sigma_fraction']:.2f}")
    assert s["ate_rmse_m"] < 0.04 and s["ate_rmse_m"] < 2.5 * s["odometry_ate_rmse_m"]
    assert 3.0 <= s["nees_mean"] <= 9.0  # within 2x under- and 1.5x over-confidence of the 6 expected
    assert s["covariance_2sigma_fraction"] >= 0.64  # 0.74 expected of an honest 3-D position
