"""The likelihood with the approximate field index: each point's term within the table's documented
bound of the exact term for the point the field stores, and the particle weights tracking the exact grid's."""

from __future__ import annotations

import numpy as np
import pytest

from rgbd_mcl.color import hsv_from_rgb
from rgbd_mcl.geometry import camera_mount, matrix_from_planar
from rgbd_mcl.map import build_index
from rgbd_mcl.mcl._field_scoring import BLOCK, TABLE_DENSITY, TABLE_SIZE, score_table
from rgbd_mcl.mcl.likelihood import SensorModel, log_likelihood
from rgbd_mcl.mcl.observation import Observation
from tests.builders import observe, wall_map


@pytest.fixture(scope="module")
def scene():
    m = wall_map()
    T_bc = camera_mount(0.8, 15.0)
    T_true = matrix_from_planar(0.5, 0.1, 0.05)
    return m, T_bc, T_true, observe(m, T_true, T_bc)


def particles(n: int, spread: float, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.vstack([rng.normal(0.5, spread, n), rng.normal(0.1, spread, n), rng.normal(0.05, spread, n)])


def field_terms(index, model: SensorModel, T_bc, obs: Observation, states) -> np.ndarray:
    """(points, particles) exact point_term(exp(-cost)) for the point the field stores for each pair's
    voxel, with the field's own float32 voxel arithmetic (so both pick the same voxel)."""
    a = index.kernel_arrays()
    inv2s2 = (0.5 / model.depth_sigma(obs.points[:, 2]) ** 2).astype(np.float32)
    inv2c2 = 0.5 / model.sigma_color**2 if model.use_color else 0.0
    r2 = np.float32(model.radius) ** 2 / np.float32(a.voxel * a.voxel)
    terms = np.empty((len(obs), states.shape[1]))
    for i in range(states.shape[1]):
        T = matrix_from_planar(*states[:, i]) @ T_bc
        R = (T[:3, :3] * a.inv_voxel).astype(np.float32)
        t = ((T[:3, 3] - a.origin) * a.inv_voxel).astype(np.float32)
        p = obs.points
        f = [R[r, 0] * p[:, 0] + R[r, 1] * p[:, 1] + R[r, 2] * p[:, 2] + t[r] for r in range(3)]
        fx, fy, fz = f
        inside = (fx >= 0) & (fy >= 0) & (fz >= 0) & (fx < a.limits[0]) & (fy < a.limits[1]) & (fz < a.limits[2])
        ix, iy, iz = (np.where(inside, c, 0).astype(np.int64) for c in f)
        b = a.coarse[((ix >> 2) * a.cdims[1] + (iy >> 2)) * a.cdims[2] + (iz >> 2)]
        slot = np.where(inside & (b >= 0), (b.astype(np.int64) << 6) | ((ix & 3) << 4) | ((iy & 3) << 2) | (iz & 3), 0)
        rec = a.cells.reshape(-1, 6)[slot]
        d2 = ((rec[:, 0] - fx) ** 2 + (rec[:, 1] - fy) ** 2 + (rec[:, 2] - fz) ** 2).astype(np.float64)
        hit = inside & (b >= 0) & (d2 < r2)
        dh = np.abs(obs.hsv[:, 0] - rec[:, 3])
        dh = 2 * np.minimum(dh, 1 - dh) * np.minimum(obs.hsv[:, 1], rec[:, 4])
        c2 = dh**2 + (obs.hsv[:, 1] - rec[:, 4]) ** 2 + (obs.hsv[:, 2] - rec[:, 5]) ** 2
        cost = d2 * a.voxel**2 * inv2s2 + c2 * inv2c2
        terms[:, i] = model.outlier + (1 - model.outlier) * np.where(hit, np.exp(-np.where(hit, cost, 0)), 0.0)
    return terms


@pytest.mark.parametrize("weighting", ["product", "sum"])
@pytest.mark.parametrize("use_color", [True, False])
@pytest.mark.parametrize("radius", [0.08, 0.05])
def test_each_point_term_is_within_the_tables_bound(scene, weighting, use_color, radius):
    m, T_bc, _, obs = scene
    model = SensorModel(weighting=weighting, use_color=use_color, radius=radius)
    index = build_index("field", m, 0.08)
    states = particles(20, 0.05)
    want = field_terms(index, model, T_bc, obs, states)
    assert 0.2 < np.mean(want > model.outlier + 1e-3) < 1.0  # matched and unmatched points both occur
    # one point per call: the kernel's log-likelihood is then that point's term (its log, or for
    # the sum weighting the log of the mean of one)
    got = np.array([log_likelihood(index, model, T_bc, Observation(obs.points[j:j + 1], obs.hsv[j:j + 1]), states)
                    for j in range(len(obs))])
    step = (1 - model.outlier) / (2 * TABLE_DENSITY)  # half a table step times the steepest slope
    if weighting == "sum":
        np.testing.assert_allclose(np.exp(got), want, rtol=0, atol=step * 1.001 + 1e-6)
    else:
        np.testing.assert_allclose(got, np.log(want), rtol=0, atol=step * 1.001 + 1e-6)


def test_a_set_of_several_blocks_scores_as_each_particle_alone(scene):
    """The kernel scores BLOCK particles at a time (their sums on the stack): a set of two blocks and a
    part, some particles off the map, gets bit for bit what each particle gets alone, and the sum of the
    reference's terms within the table's bound."""
    m, T_bc, _, obs = scene
    model = SensorModel()
    index = build_index("field", m, model.radius)
    states = particles(2 * BLOCK + 37, 0.05)
    states[0, BLOCK - 2:BLOCK + 3] += 40.0  # off the field, across the first block's end
    together = log_likelihood(index, model, T_bc, obs, states)
    alone = [log_likelihood(index, model, T_bc, obs, states[:, i:i + 1])[0] for i in range(states.shape[1])]
    np.testing.assert_array_equal(together, alone)
    want = np.log(field_terms(index, model, T_bc, obs, states)).sum(axis=0)
    step = (1 - model.outlier) / (2 * TABLE_DENSITY) / model.outlier  # the steepest slope of the log
    np.testing.assert_allclose(together, want, rtol=0, atol=len(obs) * step)
    assert np.all(together[BLOCK - 2:BLOCK + 3] == len(obs) * float(np.float32(np.log(model.outlier))))


def test_the_records_are_read_by_loads_not_gathers(scene):
    """The record loop's reads go through scalar_load: indexing the records there, LLVM makes the loop
    gathers wherever the CPU has them (AVX2 and later), which took 1.6x the time of the loads on this
    project's machine (_field_scoring). A copy compiled here, since numba shows no cached code."""
    import re

    import numba as nb

    from rgbd_mcl.mcl import _field_scoring
    from rgbd_mcl.mcl.likelihood import likelihood_call

    m, T_bc, _, obs = scene
    model = SensorModel()
    index = build_index("field", m, model.radius)
    states = particles(40, 0.05)
    out = np.zeros(40)
    arrays, _, T, pts, hsv, inv2s2, radius, _, inv2c2 = likelihood_call(index, model, T_bc, obs, states, out).args[:9]
    fresh = nb.njit(nogil=True, _nrt=False)(_field_scoring.field_score_points.py_func)
    fresh(arrays, _field_scoring.field_poses(arrays, states, T, 0, 40), pts, hsv, inv2s2, radius, inv2c2, out, 0, 40)
    np.testing.assert_array_equal(out, log_likelihood(index, model, T_bc, obs, states))
    assert not re.search(r"\svp?gather\w+\s", fresh.inspect_asm(fresh.signatures[0]))  # vgatherdps, vpgatherqd, ...


def test_the_score_table_is_the_point_term_and_ends_at_the_floor():
    table = score_table(0.05, False)
    c = np.array([0, 1, 100, TABLE_SIZE - 1])
    np.testing.assert_allclose(table[c], np.log(0.05 + 0.95 * np.exp(-c / TABLE_DENSITY)), rtol=1e-6)
    assert table[-1] == np.float32(np.log(0.05))
    np.testing.assert_allclose(score_table(0.2, True)[[0, -1]], [1.0, 0.2], rtol=1e-6)


def test_field_weights_track_the_exact_grids(scene):
    m, T_bc, _, obs = scene
    model = SensorModel()
    states = particles(300, 0.04)
    exact = log_likelihood(build_index("grid", m, model.radius), model, T_bc, obs, states)
    field = log_likelihood(build_index("field", m, model.radius), model, T_bc, obs, states)
    assert np.corrcoef(exact, field)[0, 1] > 0.98
    # the exact path's best particle is among the field's best few, and the field's best is near the top
    assert np.argmax(exact) in np.argsort(field)[-3:]
    assert np.argmax(field) in np.argsort(exact)[-3:]


def test_true_pose_scores_best_and_colour_separates_a_mirror(scene):
    m, T_bc, _, obs = scene
    model = SensorModel()
    index = build_index("field", m, model.radius)
    states = np.array([[0.5, 0.6, 0.5, 0.5], [0.1, 0.1, 0.2, 0.1], [0.05, 0.05, 0.05, 0.1]])
    assert np.argmax(log_likelihood(index, model, T_bc, obs, states)) == 0
    swapped = Observation(obs.points, hsv_from_rgb(np.where(obs.hsv[:, :1] > 0.5, [[220, 30, 30]], [[30, 30, 220]])))
    truth = states[:, :1]
    assert log_likelihood(index, model, T_bc, swapped, truth) < log_likelihood(index, model, T_bc, obs, truth) - 10
