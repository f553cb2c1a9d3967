import numpy as np
import pytest
from scipy.spatial import cKDTree

from rgbd_mcl.color import hsv_from_rgb
from rgbd_mcl.geometry import camera_mount, matrix_from_planar
from rgbd_mcl.map import build_index
from rgbd_mcl.mcl.likelihood import SensorModel, log_likelihood
from rgbd_mcl.mcl.observation import Observation
from rgbd_mcl.studies.baseline import log_likelihood_reference
from tests.builders import observe, wall_map


@pytest.fixture(scope="module")
def scene():
    m = wall_map()
    T_bc = camera_mount(0.8, 15.0)
    T_true = matrix_from_planar(0.5, 0.1, 0.05)
    return m, T_bc, T_true, observe(m, T_true, T_bc)


@pytest.mark.parametrize("weighting", ["product", "sum"])
@pytest.mark.parametrize("use_color", [True, False])
@pytest.mark.parametrize("index_name", ["grid", "octree"])
def test_fused_kernel_matches_the_scipy_reference(scene, weighting, use_color, index_name):
    m, T_bc, _, obs = scene
    rng = np.random.default_rng(1)
    states = np.vstack([rng.normal(0.5, 0.05, 50), rng.normal(0.1, 0.05, 50), rng.normal(0.05, 0.05, 50)])
    model = SensorModel(weighting=weighting, use_color=use_color)
    index = build_index(index_name, m, model.radius)
    ours = log_likelihood(index, model, T_bc, obs, states)
    ref = log_likelihood_reference(m, cKDTree(m.xyz), model, T_bc, obs, states)
    np.testing.assert_allclose(ours, ref, rtol=1e-4, atol=1e-4)


def test_true_pose_scores_best_and_colour_separates_a_mirror(scene):
    m, T_bc, _, obs = scene
    model = SensorModel()
    index = build_index("grid", m, model.radius)
    states = np.array([[0.5, 0.6, 0.5, 0.5], [0.1, 0.1, 0.2, 0.1], [0.05, 0.05, 0.05, 0.1]])
    ll = log_likelihood(index, model, T_bc, obs, states)
    assert np.argmax(ll) == 0
    # Mirror the observation's colours (red <-> blue): geometry alone cannot tell, colour can.
    swapped = Observation(obs.points, hsv_from_rgb(np.where(obs.hsv[:, :1] > 0.5, [[220, 30, 30]], [[30, 30, 220]])))
    geo = SensorModel(use_color=False)
    truth = states[:, :1]
    assert log_likelihood(index, geo, T_bc, swapped, truth) == pytest.approx(log_likelihood(index, geo, T_bc, obs, truth))
    assert log_likelihood(index, model, T_bc, swapped, truth) < log_likelihood(index, model, T_bc, obs, truth) - 10


def test_an_unmapped_object_cannot_zero_a_particle(scene):
    m, T_bc, _, obs = scene
    model = SensorModel()
    index = build_index("grid", m, model.radius)
    clutter = Observation(np.vstack([obs.points, np.tile([[0.0, 0.0, 1.0]], (30, 1))]),
                          np.vstack([obs.hsv, np.zeros((30, 3))]))
    truth = np.array([[0.5], [0.1], [0.05]])
    ll = log_likelihood(index, model, T_bc, clutter, truth)
    assert np.isfinite(ll).all()
    assert ll[0] >= log_likelihood(index, model, T_bc, obs, truth)[0] + 30 * np.log(model.outlier) - 1e-6


def test_a_costlier_correction_is_cut_into_fewer_particles_per_call(scene):
    """A 5 m radius at the octree ran one compiled call for all 200 particles, and Ctrl-C waited 14 s
    for it; the chunk shrinks with the radius squared and the points, never below 1, and the result is
    the same however the call is cut."""
    from rgbd_mcl.mcl.executor import CHUNK
    from rgbd_mcl.mcl.likelihood import correction_chunk, likelihood_call
    from rgbd_mcl.parallel import make_executor

    assert correction_chunk(0.08, 300) == CHUNK == correction_chunk(0.02, 50)  # never more than CHUNK
    assert correction_chunk(0.08, 600) == CHUNK // 2 and correction_chunk(0.16, 300) == CHUNK // 4
    assert correction_chunk(5.0, 300) == 1 and correction_chunk(5.0, 100_000) == 1
    m, T_bc, _, obs = scene
    rng = np.random.default_rng(2)
    states = np.vstack([rng.normal(0.5, 0.05, 40), rng.normal(0.1, 0.05, 40), rng.normal(0.05, 0.05, 40)])
    model = SensorModel(radius=1.0)
    index = build_index("octree", m, model.radius)
    out = np.empty(40)
    call = likelihood_call(index, model, T_bc, obs, states, out)
    assert call.chunk == correction_chunk(1.0, len(obs)) < 40
    with make_executor("pool", 2) as executor:
        executor.run(call, 0, 40)
    np.testing.assert_array_equal(out, log_likelihood(index, model, T_bc, obs, states))
