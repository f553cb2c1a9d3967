"""Motion adaptation: a slipping wheel widens the motion noise of the frames the camera disagrees with,
and only those."""

import math

import numpy as np
import pytest

from rgbd_mcl.datasets.base import Step
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import camera_mount, matrix_from_planar
from rgbd_mcl.map.index import build_index
from rgbd_mcl.mcl.adaptation import AdaptationState, MotionAdaptation
from rgbd_mcl.mcl.filter import FilterConfig, ParticleFilter, filter_config_from_dict
from rgbd_mcl.mcl.motion import MotionNoise, odometry_increment
from rgbd_mcl.parallel import make_executor
from tests.builders import observe


@pytest.fixture(scope="module")
def room(room_map):
    return room_map, build_index("grid", room_map, 0.08), camera_mount(1.0, 10.0)


def slipping_drive(m, T_bc, n=36, burst=range(12, 24)):
    """Across the room at 2 cm a frame; during ``burst`` a spinning wheel reads 4.5 cm a frame (30 cm
    of slip in all)."""
    steps, x_odom = [], 1.0
    for i in range(n):
        T_true = matrix_from_planar(1.0 + 0.02 * i, 1.5, 0.0)
        x_odom += 0.0 if i == 0 else (0.045 if i in burst else 0.02)
        steps.append(Step(float(i), matrix_from_planar(x_odom, 1.5, 0.0), observe(m, T_true, T_bc, seed=i), T_true))
    return steps


def drive(room, steps, adaptation, state="planar", executor=None):
    _, index, T_bc = room
    cfg = FilterConfig(particles=150, points=150, state=state, seed=3, motion_adaptation=adaptation)
    mcl = ParticleFilter(index, T_bc, cfg, executor)
    mcl.init_tracking(steps[0].T_map_base_true, np.array([0.01, 0.01, 0.01]) if state == "planar" else None)
    errors, widened, previous = [], [], steps[0].T_odom_base
    for s in steps:
        est = mcl.step(odometry_increment(previous, s.T_odom_base), s.sensor)
        previous = s.T_odom_base
        errors.append(float(np.linalg.norm(est.state[:2] - s.T_map_base_true[:2, 3])))
        widened.append(mcl.widened)
    return np.array(errors), np.array(widened), mcl


def test_a_slipping_wheel_is_caught_only_with_adaptation(room):
    steps = slipping_drive(room[0], room[2])
    fixed, _, _ = drive(room, steps, None)
    adapted, widened, mcl = drive(room, steps, MotionAdaptation())
    assert fixed.max() > 0.08  # 2.5 cm of slip a frame outruns the configured noise
    assert adapted.max() < 0.03, adapted.round(3)
    assert widened[12:24].all()  # the burst's frames widened ...
    assert not widened[:12].any() and widened[24:].sum() <= 2  # ... and the clean ones hardly
    assert mcl.states.shape[1] == 150  # the doubled set is resampled back to the configured count
    assert mcl.adaptation is not None and mcl.adaptation.sideways == 0  # slip along the travel explains it


def test_a_6dof_state_follows_the_burst_too(room):
    """Six dimensions to spread the wide half over: widened along the travel it still finds the slip
    (twice the noise in every direction left the set 7-11 cm off after the burst, widening to the end)."""
    steps = slipping_drive(room[0], room[2])
    fixed, _, _ = drive(room, steps, None, "6dof")
    adapted, widened, mcl = drive(room, steps, MotionAdaptation(), "6dof")
    assert fixed[-10:].min() > 0.08
    assert adapted[-10:].max() < 0.01, adapted.round(3)
    assert widened[12:24].sum() >= 4 and not widened[:12].any() and widened[24:].sum() <= 2
    assert mcl.adaptation is not None and mcl.adaptation.widened == widened.sum()


def pushed_drive(m, T_bc, n=36, at=12, push=0.2):
    """Across the room at 2 cm a frame, pushed 20 cm to its left at frame ``at``; the wheels feel nothing."""
    steps = []
    for i in range(n):
        T_true = matrix_from_planar(1.0 + 0.02 * i, 1.5 + (push if i >= at else 0.0), 0.0)
        T_odom = matrix_from_planar(1.0 + 0.02 * i, 1.5, 0.0)
        steps.append(Step(float(i), T_odom, observe(m, T_true, T_bc, seed=i), T_true))
    return steps


@pytest.mark.parametrize("state", ["planar", "6dof"])
def test_a_push_sideways_is_found_within_a_few_frames(room, state):
    """Widened along the travel only, the set crept back about 1 cm a frame and was still more than 10 cm
    off 10-13 frames after the push; the sideways part is within 1 cm from 10 frames after it on."""
    steps = pushed_drive(room[0], room[2])
    fixed, _, _ = drive(room, steps, None, state)
    travel, _, _ = drive(room, steps, MotionAdaptation(sideways=False), state)
    adapted, widened, mcl = drive(room, steps, MotionAdaptation(), state)
    assert min(fixed[22:26].min(), travel[22:26].min()) > 0.1
    assert adapted[22:].max() < 0.01, adapted.round(3)
    assert widened[12:22].any() and not widened[:12].any()
    assert mcl.adaptation is not None and 0 < mcl.adaptation.sideways <= mcl.adaptation.widened


def test_a_sideways_part_that_fits_no_better_is_not_kept(room):
    """A frame nothing explains (the camera sees the room from the far wall) disagrees after the travel
    part too; a sideways part that fits no better would only spread the set where the camera cannot
    tell, so the frame's mixture stays two parts."""
    m, index, T_bc = room
    steps = slipping_drive(m, T_bc, n=24, burst=range(0))
    T_elsewhere = matrix_from_planar(3.0, 2.5, np.pi)
    steps[20] = steps[20]._replace(sensor=observe(m, T_elsewhere, T_bc, seed=20))
    mcl = ParticleFilter(index, T_bc, FilterConfig(particles=150, points=150, seed=3))
    mcl.init_tracking(steps[0].T_map_base_true, np.array([0.01, 0.01, 0.01]))
    previous, sizes = steps[0].T_odom_base, []
    for s in steps:
        mcl.step(odometry_increment(previous, s.T_odom_base), s.sensor)
        previous = s.T_odom_base
        sizes.append(mcl.weighted_particles()[0].shape[1] if mcl.widened else 0)
    assert sizes[20] == 300, sizes
    assert mcl.adaptation is not None and mcl.adaptation.sideways == 0


def test_clean_odometry_is_never_widened(room):
    steps = slipping_drive(room[0], room[2], burst=range(0))
    fixed, _, _ = drive(room, steps, None)
    adapted, widened, _ = drive(room, steps, MotionAdaptation())
    assert widened.sum() <= 1
    assert adapted.mean() < fixed.mean() + 0.002


def test_the_same_trajectory_for_every_strategy(room):
    steps = slipping_drive(room[0], room[2])
    serial, widened, _ = drive(room, steps, MotionAdaptation())
    assert widened.any()
    for strategy in ("create-join", "pool", "prange"):
        with make_executor(strategy, 2) as ex:
            other, _, _ = drive(room, steps, MotionAdaptation(), executor=ex)
        np.testing.assert_array_equal(other, serial)


def test_the_running_level_learns_slowly_after_a_disagreement():
    state = AdaptationState(MotionAdaptation(threshold=0.8, alpha=0.1))
    assert not state.disagrees(0.0)  # no level yet: the first fit sets it
    state.settle(0.5, disagreed=False)
    assert state.level == 0.5 and state.disagrees(0.39) and not state.disagrees(0.41)
    state.settle(0.3, disagreed=True)
    assert state.level == pytest.approx(0.5 - 0.01 * 0.2)
    state.settle(0.3, disagreed=False)
    assert state.level == pytest.approx(0.498 - 0.1 * 0.198)
    state.reset()
    assert math.isnan(state.level)


def test_wider_noise_is_every_sigma_scaled():
    noise = MotionNoise()
    wide = noise.scaled(2.0)
    u = np.array([0.1, 0.0, 0.2])
    np.testing.assert_allclose(wide.planar_sigma(u), 2 * noise.planar_sigma(u))


@pytest.mark.parametrize("rows", [3, 7])
@pytest.mark.parametrize("along, widened", [("travel", {3: [0, 2], 7: [0, 5]}), ("sideways", {3: [1], 7: [1]})])
def test_a_wide_part_is_wider_along_its_rows_only(rows, along, widened):
    """Forward translation and yaw, where slipping wheels err, or sideways, where a push carries the
    robot; every other row as before."""
    from rgbd_mcl.mcl.motion import prediction_call

    states = np.zeros((rows, 4))
    if rows == 7:
        states[6] = 1.0
    T_u = np.eye(4)
    T_u[0, 3] = 0.05
    ordinary = prediction_call(states, T_u, MotionNoise(), np.uint64(1)).args[2]
    wide = prediction_call(states, T_u, MotionNoise(), np.uint64(1), widen=8.0, along=along).args[2]
    np.testing.assert_allclose(wide[widened[rows]], 8.0 * ordinary[widened[rows]])
    others = np.setdiff1d(np.arange(len(ordinary)), widened[rows])
    np.testing.assert_array_equal(wide[others], ordinary[others])


@pytest.mark.parametrize("field, value", [("threshold", 1.5), ("inflation", 1.0), ("alpha", 0.0),
                                          ("top_fraction", 2.0), ("inflation", "wide"),
                                          ("sideways", "no")])
def test_adaptation_config_is_checked(field, value):
    with pytest.raises(ConfigError, match=f"motion_adaptation.{field}"):
        MotionAdaptation(**{field: value})


def test_a_config_file_turns_it_off_or_tunes_it():
    assert filter_config_from_dict({"motion_adaptation": None}).motion_adaptation is None
    assert filter_config_from_dict({"motion_adaptation": {"inflation": 3}}).motion_adaptation == MotionAdaptation(
        inflation=3.0)
    with pytest.raises(ConfigError, match="motion_adaptation: unknown field"):
        filter_config_from_dict({"motion_adaptation": {"wider": 3}})
    with pytest.raises(ConfigError, match="motion_adaptation: expected a MotionAdaptation or None"):
        filter_config_from_dict({"motion_adaptation": "on"})
