"""The Rerun recording, read back with Rerun's own reader (skipped without rerun-sdk)."""

from __future__ import annotations

import numpy as np
import pytest

from rgbd_mcl.map.point_map import ColorPointMap
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.pipeline.run import Record, run
from rgbd_mcl.pipeline.snapshots import pose_rows
from tests.builders import T_BC, K, route
from tests.pipeline.test_filter_state import CONFIG, steps_of

pytest.importorskip("rerun")
from rerun.chunk import RrdReader

from rgbd_mcl.recording import RerunRecorder


def read_back(path) -> dict[str, dict[str, list]]:
    """entity path -> column -> its non-null values over every chunk (static first, then by iteration)."""
    rows: dict[str, list[dict]] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        rows.setdefault(chunk.entity_path, []).extend(chunk.to_record_batch().to_pylist())
    out: dict[str, dict[str, list]] = {}
    for entity, entity_rows in rows.items():
        entity_rows.sort(key=lambda r: -1 if r.get("iteration") is None else r["iteration"])
        cols = out.setdefault(entity, {})
        for row in entity_rows:
            for name, value in row.items():
                if value is not None:
                    cols.setdefault(name, []).append(value)
    return out


def test_recording_holds_map_particles_estimate_paths_images_and_scalars(tmp_path, room_map: ColorPointMap) -> None:
    poses = route(5)
    loc = Localizer(room_map, K, T_BC, CONFIG)
    loc.initialize(poses[0])
    particles: list[np.ndarray] = []

    def keep(localizer: Localizer, record: Record, step) -> None:
        particles.append(pose_rows(localizer.filter.weighted_particles()[0])[:, :3])

    path = tmp_path / "run.rrd"
    with RerunRecorder(path) as recorder:
        records = run(loc, steps_of(poses), observers=[keep, recorder])
    got = read_back(path)
    assert len(got["/world/map"]["Points3D:positions"][0]) == len(room_map)  # the map, once, static
    assert "iteration" not in got["/world/map"]
    rows = got["/world/particles"]
    assert rows["iteration"] == [0, 1, 2, 3, 4]
    for logged, expected in zip(rows["Points3D:positions"], particles, strict=True):
        np.testing.assert_allclose(np.array(logged), expected, atol=1e-5)
    est = got["/world/estimate"]
    translations = [t[0] for t in est["Transform3D:translation"]]
    np.testing.assert_allclose(translations, [r.T_map_base[:3, 3] for r in records], atol=1e-5)
    assert len(got["/world/estimate_covariance"]["Ellipsoids3D:half_sizes"]) == 5
    np.testing.assert_allclose(got["/world/groundtruth_path"]["LineStrips3D:strips"][-1][0], poses[:, :3, 3],
                               atol=1e-5)
    assert "Pinhole:image_from_camera" in got["/world/estimate/camera/image"]
    assert len(got["/world/estimate/camera/image/rgb"]["EncodedImage:blob"]) == 5
    depth = got["/world/estimate/camera/image/depth"]
    assert len(depth["DepthImage:buffer"]) == 5
    particles_plot = np.array(got["/plots/particles"]["Scalars:scalars"])
    np.testing.assert_allclose(particles_plot[:, 0], [r.estimate.ess for r in records], rtol=1e-6)
    assert (particles_plot[:, 1] == CONFIG.particles).all()
    position = np.array(got["/plots/position_cm"]["Scalars:scalars"])
    np.testing.assert_allclose(position[:, 0], [100 * r.position_error_m for r in records], rtol=1e-6)
    assert np.array(got["/plots/timing_ms"]["Scalars:scalars"]).shape == (5, 3)
    assert got["/plots/timing_ms"]["SeriesLines:names"] == [["predict", "correct", "estimate", "resample"]]


def test_quaternions_agree_with_scipy() -> None:
    from scipy.spatial.transform import Rotation

    from rgbd_mcl.recording import _quat_xyzw

    for R in Rotation.random(100, random_state=3).as_matrix():
        q, ref = _quat_xyzw(R), Rotation.from_matrix(R).as_quat()
        assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-9
