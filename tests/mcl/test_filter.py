import dataclasses
import re

import numpy as np
import pytest

from rgbd_mcl._limits import BYTES_PER_PARTICLE, MAX_SEED, max_particles
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.geometry import camera_mount, matrix_from_planar
from rgbd_mcl.map import ColorPointMap, build_index
from rgbd_mcl.map.free_space import FreeSpace
from rgbd_mcl.mcl._random import generator, normals, stream_key
from rgbd_mcl.mcl.estimation import effective_sample_size, normalised_weights
from rgbd_mcl.mcl.filter import _PREDICT, FilterConfig, ParticleFilter, filter_config_from_dict
from rgbd_mcl.mcl.kld import KLDConfig, kld_particle_count
from rgbd_mcl.mcl.likelihood import SensorModel
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.mcl.motion import MotionNoise
from rgbd_mcl.mcl.observation import Observation
from rgbd_mcl.mcl.resampling import paper_parents
from rgbd_mcl.mcl.state import level_states, perturbed_states, state_from_matrix
from rgbd_mcl.parallel import STRATEGY_NAMES, make_executor
from rgbd_mcl.pipeline.run import run
from tests.builders import observe, steps_towards_wall, wall_map


@pytest.fixture(scope="module")
def world():
    m = wall_map()
    return m, build_index("grid", m, 0.08), camera_mount(0.8, 15.0)


def odometry_x_error(steps):
    """Dead reckoning's error along x (odometry and map share the start pose here)."""
    return np.array([abs(s.T_odom_base[0, 3] - s.T_map_base_true[0, 3]) for s in steps])


def test_tracking_corrects_odometry_drift(world):
    m, index, T_bc = world
    mcl = Localizer(index.point_map, None, T_bc, FilterConfig(particles=200, seed=1), index=index)
    steps = steps_towards_wall(m, T_bc)
    mcl.initialize(steps[0].T_map_base_true)
    records = run(mcl, steps)
    # x is observable from the wall (odometry alone ends 4 cm off); y is not, so it is left out.
    x_err = [abs(r.T_map_base[0, 3] - s.T_map_base_true[0, 3]) for r, s in zip(records, steps)]
    assert max(x_err[5:]) < 0.02
    assert np.mean(x_err[-5:]) < odometry_x_error(steps)[-5:].mean() / 3
    assert all(r.yaw_error_deg < 2.0 for r in records[5:])


def test_predict_only_when_no_observation(world):
    _, index, T_bc = world
    mcl = ParticleFilter(index, T_bc, FilterConfig(particles=16))
    mcl.init_tracking(np.eye(4))
    before = mcl.states.copy()
    mcl.step(matrix_from_planar(0.1, 0.0, 0.0), None)
    assert np.allclose(mcl.states[0] - before[0], 0.1 * np.cos(before[2]), atol=0.02)
    assert np.allclose(mcl.log_weights, -np.log(16))


def test_without_resampling_the_weights_of_two_corrections_multiply(world):
    """nav2_amcl's resample_interval: a correction that is not followed by resampling keeps its weights,
    and the next correction multiplies into them (log weights add); the particles stay where they are."""
    m, index, T_bc = world
    steps = steps_towards_wall(m, T_bc, n=2)
    mcl = ParticleFilter(index, T_bc, FilterConfig(particles=32, seed=2))
    mcl.init_tracking(steps[0].T_map_base_true)
    mcl.step(np.eye(4), steps[0].sensor, resample=False)
    first = mcl.log_weights.copy()
    assert np.ptp(first) > 0  # weighted, not uniform
    mcl.step(np.eye(4), steps[1].sensor, resample=False)
    alone = ParticleFilter(index, T_bc, FilterConfig(particles=32, seed=2))
    alone.set_particles(mcl.states.copy())
    alone.iteration = mcl.iteration - 1
    alone.correct(steps[1].sensor)
    np.testing.assert_allclose(mcl.log_weights, first + alone.log_weights, rtol=1e-12)
    mcl.step(np.eye(4), steps[1].sensor)  # resampled: uniform again
    assert np.allclose(mcl.log_weights, mcl.log_weights[0])


def test_same_seed_same_trajectory_and_another_seed_differs(world):
    m, index, T_bc = world
    steps = steps_towards_wall(m, T_bc, n=6)

    def trajectory(seed):
        mcl = Localizer(index.point_map, None, T_bc, FilterConfig(particles=64, seed=seed), index=index)
        mcl.initialize(steps[0].T_map_base_true)
        return np.array([r.estimate.state for r in run(mcl, steps)])

    np.testing.assert_array_equal(trajectory(3), trajectory(3))
    assert not np.array_equal(trajectory(3), trajectory(4))


@pytest.mark.parametrize("resampling", ["paper", "systematic"])
def test_trajectory_is_bit_identical_for_every_strategy_and_thread_count(world, resampling):
    m, index, T_bc = world
    steps = steps_towards_wall(m, T_bc, n=5)
    results = {}
    for strategy in STRATEGY_NAMES:
        for threads in [1] if strategy == "serial" else [1, 2, 3, 4]:
            with make_executor(strategy, threads) as ex:
                mcl = Localizer(index.point_map, None, T_bc, FilterConfig(particles=50, resampling=resampling), index=index, executor=ex)
                mcl.initialize(steps[0].T_map_base_true)
                run(mcl, steps)
                results[strategy, threads] = (mcl.filter.states.copy(), mcl.filter.log_weights.copy())
    reference = results["serial", 1]
    for key, (states, logw) in results.items():
        np.testing.assert_array_equal(states, reference[0], err_msg=str(key))
        np.testing.assert_array_equal(logw, reference[1], err_msg=str(key))


def test_6dof_state_tracks_too(world):
    m, index, T_bc = world
    mcl = Localizer(index.point_map, None, T_bc, FilterConfig(particles=200, state="6dof", seed=2), index=index)
    steps = steps_towards_wall(m, T_bc)
    mcl.initialize(steps[0].T_map_base_true)
    records = run(mcl, steps)
    x_err = [abs(r.T_map_base[0, 3] - s.T_map_base_true[0, 3]) for r, s in zip(records, steps)]
    assert max(x_err[5:]) < 0.03
    assert np.mean(x_err[-5:]) < odometry_x_error(steps)[-5:].mean() / 3


def test_bad_configuration_is_refused():
    with pytest.raises(ConfigError, match="particles"):
        FilterConfig(particles=1)
    with pytest.raises(ConfigError, match="resampling"):
        FilterConfig(resampling="magic")  # type: ignore[arg-type]


def test_prediction_noise_is_keyed_by_seed_and_iteration_with_the_motion_model_spread(world):
    """From particles at the origin a 10 cm step spreads x and y by 0.05 * 0.1 + 0.003 = 8 mm and yaw by
    0.02 * 0.1 + 0.002 = 4 mrad (the default MotionNoise); each iteration draws fresh noise."""
    _, index, T_bc = world
    n = 4000
    mcl = ParticleFilter(index, T_bc, FilterConfig(particles=n, seed=9))
    T_u = matrix_from_planar(0.1, 0.0, 0.0)
    moved = []
    for iteration in (5, 6):
        mcl.set_particles(np.zeros((3, n)))
        mcl.iteration = iteration
        mcl.predict(T_u)
        moved.append(mcl.states.copy())
    a, b = moved
    np.testing.assert_allclose(a.std(axis=1), [0.008, 0.008, 0.004], rtol=0.05)
    np.testing.assert_allclose(a.mean(axis=1), [0.1, 0.0, 0.0], atol=5e-4)
    assert np.corrcoef(a[0], b[0])[0, 1] < 0.1  # not the same draws again
    # particle i's noise comes from counters 4 i, 4 i + 1, 4 i + 2 of the key (seed, iteration, predict)
    key = stream_key(9, 5, _PREDICT)
    expected = np.array([normals(key, 4 * i, 3) for i in range(n)]).T * np.array([[0.008], [0.008], [0.004]])
    expected[0] += 0.1
    np.testing.assert_allclose(a, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("state", ["planar", "6dof"])
def test_tracking_start_has_the_default_spread_and_wrapped_angles(world, state):
    """Default start spread: 5 cm in x and y, 3 deg of yaw (planar); 5, 5, 2 cm and 2 deg about each axis
    of the base (6-DOF, a rotation vector in the base frame), drawn around the pose; a start heading near
    +pi wraps into [-pi, pi) (planar), unit quaternions (6-DOF)."""
    from scipy.spatial.transform import Rotation

    from rgbd_mcl.mcl.state import matrices_from_states

    _, index, T_bc = world
    n = 20000
    mcl = ParticleFilter(index, T_bc, FilterConfig(particles=n, state=state, seed=5))
    yaw = np.pi - 0.01
    T = matrix_from_planar(4.0, -3.5, yaw)  # beyond +-pi: positions must not be wrapped
    mcl.init_tracking(T)
    if state == "planar":
        sigma = [0.05, 0.05, np.deg2rad(3)]
        offset = mcl.states - np.array([4.0, -3.5, yaw])[:, None]
        offset[-1] = (offset[-1] + np.pi) % (2 * np.pi) - np.pi  # yaw about +-pi
        assert (np.abs(mcl.states[-1]) <= np.pi).all() and (mcl.states[-1] < 0).any()  # wrapped, not > pi
    else:
        sigma = [0.05, 0.05, 0.02] + [np.deg2rad(2)] * 3
        poses = matrices_from_states(mcl.states)
        rotvec = Rotation.from_matrix(np.swapaxes(poses[:, :3, :3], 1, 2) @ T[:3, :3]).inv().as_rotvec()
        offset = np.vstack([(poses[:, :3, 3] - T[:3, 3]).T, rotvec.T])
        np.testing.assert_allclose(np.linalg.norm(mcl.states[3:], axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(offset.std(axis=1), sigma, rtol=0.03)
    np.testing.assert_allclose(offset.mean(axis=1), 0.0, atol=0.002)
    again = ParticleFilter(index, T_bc, FilterConfig(particles=n, state=state, seed=6))
    again.init_tracking(T)
    assert not np.array_equal(again.states, mcl.states)  # another seed, another draw




# -- configuration: every refusal names its field, every bound is where the message says ---------------

ONE_POINT = ColorPointMap(np.zeros((1, 3), np.float32), np.zeros((1, 3), np.float32))


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"particles": 3}, "particles: expected a value >= 4 and <= "),
        ({"particles": max_particles() + 1}, re.escape(f"particles: expected a value >= 4 and <= {max_particles():g} "
                                                       f"(the memory budget / {BYTES_PER_PARTICLE} bytes), got")),
        ({"particles": 10.5}, "config.particles: expected a whole number, got 10.5"),
        ({"points": 0}, "points: expected a value >= 1 and <= 1e+07, got 0"),
        ({"seed": -1}, f"seed: expected a value >= 0 and <= {MAX_SEED:g}, got -1"),
        ({"seed": MAX_SEED + 1}, f"seed: expected a value >= 0 and <= {MAX_SEED:g}, got {MAX_SEED + 1}"),
        ({"motion": "fast"}, "motion: expected a MotionNoise (an object of its fields), got 'fast'"),
        ({"sensor": MotionNoise()}, "sensor: expected a SensorModel (an object of its fields), got MotionNoise("),
        ({"state": "3d"}, "state: expected 'planar' or '6dof', got '3d'"),
        ({"resampling": "magic"}, "resampling: expected one of ('paper', 'systematic'), got 'magic'"),
        ({"adaptive": {"max_particles": 10}}, "adaptive: expected a KLDConfig or None, got dict"),
        ({"regeneration_sigma": (0.01, 0.01)}, r"regeneration_sigma: expected 3 \(planar: m, m, rad\) or 6"),
        ({"regeneration_sigma": (0.01,) * 4}, "regeneration_sigma: expected 3"),
        ({"regeneration_sigma": (0.01, -0.01, 0.0)}, r"values >= 0, at most 10 m and 3.142 rad, got \(0.01, -0.01, 0.0\)"),
        ({"regeneration_sigma": (0.01, 0.01, 4.0)}, "at most 10 m and 3.142 rad, got"),
        ({"regeneration_sigma": (11.0, 0.01, 0.0)}, "at most 10 m and 3.142 rad, got"),
        ({"regeneration_sigma": (0.01, float("nan"), 0.0)}, "regeneration_sigma"),
        ({"regeneration_sigma": (0.01, float("inf"), 0.0)}, "regeneration_sigma"),
        ({"regeneration_sigma": (0.01, True, 0.0)}, "regeneration_sigma"),
        ({"regeneration_sigma": (0.01, "0.1", 0.0)}, "regeneration_sigma"),
        ({"regeneration_sigma": "abc"}, r"regeneration_sigma: expected 3 \(planar.* got 'abc'"),
    ],
)
def test_each_bad_field_is_refused_with_its_name_and_bound(fields, message):
    with pytest.raises(ConfigError) as info:
        FilterConfig(**fields)
    assert re.search(message if "\\" in message else re.escape(message), str(info.value)), str(info.value)


@pytest.mark.parametrize("cls, field, value, message", [
    (MotionNoise, "trans_per_m", 1e300, "motion.trans_per_m: expected a value >= 0 and <= 10, got 1e+300"),
    (MotionNoise, "rot_floor", 2.0, "motion.rot_floor: expected a value >= 0 and <= 1, got 2.0"),
    (SensorModel, "map_sigma", 1e300, "sensor.map_sigma: expected a value >= 1e-05 and <= 1, got 1e+300"),
    (SensorModel, "depth_sigma_quadratic", 5.0, "sensor.depth_sigma_quadratic: expected a value >= 0 and <= 1"),
    (SensorModel, "sigma_color", 1e300, "sensor.sigma_color: expected a value >= 0.0001 and <= 10, got 1e+300"),
    (SensorModel, "effective_points", 1e9, "sensor.effective_points: expected a value > 0 and <= 100000"),
])
def test_noise_has_an_upper_bound(cls, field, value, message):
    """An enormous sigma was taken and ended in an infinite ATE or an internal error mid-run."""
    with pytest.raises(ConfigError, match=re.escape(message)):
        cls(**{field: value})


@pytest.mark.parametrize("field, value, message", [
    ("sigma_color", 1e-300, "sensor.sigma_color: expected a value >= 0.0001 and <= 10, got 1e-300"),
    ("map_sigma", 1e-300, "sensor.map_sigma: expected a value >= 1e-05 and <= 1, got 1e-300"),
    ("radius", 1e-300, "sensor.radius: expected a value >= 0.001 and <= 5, got 1e-300"),
])
def test_noise_and_radius_have_a_lower_bound(field, value, message):
    """1e-300 squared is 0: sigma_color ended in a ZeroDivisionError at the first correction, map_sigma
    (with the camera's terms 0) in divide-by-zero warnings, the radius in a negative grid size."""
    with pytest.raises(ConfigError, match=re.escape(message)):
        SensorModel(**{field: value})


@pytest.mark.parametrize("state", ["planar", "6dof"])
@pytest.mark.parametrize("end", ["largest", "smallest"])
def test_the_accepted_noise_at_either_end_runs_to_finite_weights(world, state, end):
    """Every noise at its bound: a useless filter, but one that runs (no inf or NaN in states or weights)."""
    from rgbd_mcl.mcl import likelihood
    from rgbd_mcl.mcl import motion as motion_module
    from rgbd_mcl.mcl.filter import MAX_REGENERATION

    _, index, T_bc = world
    motion = MotionNoise(**{f.name: motion_module.MAX_FLOOR if f.name.endswith("_floor") else motion_module.MAX_SLOPE
                            for f in dataclasses.fields(MotionNoise)})
    top = likelihood.MAX_SIGMA_M
    sensor = SensorModel(map_sigma=top, depth_sigma_base=top, depth_sigma_quadratic=top,
                         sigma_color=likelihood.MAX_SIGMA_COLOR, effective_points=likelihood.MAX_EFFECTIVE_POINTS)
    if end == "smallest":
        sensor = SensorModel(map_sigma=likelihood.MIN_SIGMA_M, depth_sigma_base=0.0, depth_sigma_quadratic=0.0,
                             sigma_color=likelihood.MIN_SIGMA_COLOR, radius=likelihood.MIN_RADIUS,
                             effective_points=likelihood.MAX_EFFECTIVE_POINTS)
    m, rad = MAX_REGENERATION["m"], MAX_REGENERATION["rad"]
    sigma = (m, m, rad) if state == "planar" else (m,) * 3 + (rad,) * 3
    mcl = ParticleFilter(index, T_bc, FilterConfig(particles=64, points=50, state=state, motion=motion, sensor=sensor,
                                                   regeneration_sigma=sigma))
    T = matrix_from_planar(0.5, 0.4, 0.0)
    mcl.init_tracking(T)
    for _ in range(3):
        mcl.step(matrix_from_planar(0.1, 0.0, 0.1), observe(index.point_map, T, T_bc, n=50, seed=1))
        assert np.isfinite(mcl.states).all() and np.isfinite(mcl.log_weights).all()


@pytest.mark.parametrize(
    "fields",
    [{"particles": 4}, {"particles": max_particles()}, {"points": 1}, {"seed": 0}, {"seed": MAX_SEED},
     {"regeneration_sigma": [0, 0, 0]}, {"regeneration_sigma": (0.0,) * 6}, {"adaptive": KLDConfig(10, 100)},
     {"state": "6dof", "resampling": "systematic"}],
)
def test_values_on_the_bounds_are_accepted(fields):
    config = FilterConfig(**fields)
    for key, value in fields.items():
        assert getattr(config, key) == value


@pytest.mark.parametrize(
    ("state", "sigma", "expected"),
    [
        ("planar", (0.1, 0.2, 0.3), [0.1, 0.2, 0.3]),
        ("6dof", (0.1, 0.2, 0.3), [0.1, 0.2, 0.1, 0.3, 0.3, 0.3]),  # z like x, roll and pitch like yaw
        ("planar", (0.1, 0.2, 0.3, 0.4, 0.5, 0.6), [0.1, 0.2, 0.6]),  # x, y and the rotation about z
        ("6dof", (0.1, 0.2, 0.3, 0.4, 0.5, 0.6), [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]),
    ],
)
def test_dimensions_and_regeneration_sigma_per_state(state, sigma, expected):
    config = FilterConfig(state=state, regeneration_sigma=sigma)
    assert (config.dim, config.rows) == ((3, 3) if state == "planar" else (6, 7))
    np.testing.assert_array_equal(config.regeneration(), expected)
    whole = FilterConfig(state=state, regeneration_sigma=(0, 0, 1))  # whole numbers are accepted ...
    assert whole.regeneration().dtype == np.float64  # ... and handed to the kernels as floats


def test_filter_config_from_a_summary_dict_round_trips_nested_fields():
    data = {
        "particles": 50, "points": 40, "state": "6dof", "resampling": "systematic", "seed": 7,
        "motion": {"trans_per_m": 0.2, "rot_floor": 0.01}, "sensor": {"radius": 0.05, "weighting": "sum"},
        "adaptive": {"min_particles": 10, "max_particles": 100}, "regeneration_sigma": [0.1, 0.2, 0.3],
    }
    expected = FilterConfig(
        particles=50, points=40, state="6dof", resampling="systematic", seed=7,
        motion=MotionNoise(trans_per_m=0.2, rot_floor=0.01), sensor=SensorModel(radius=0.05, weighting="sum"),
        adaptive=KLDConfig(min_particles=10, max_particles=100), regeneration_sigma=(0.1, 0.2, 0.3),
    )
    assert filter_config_from_dict(data) == expected
    assert filter_config_from_dict({}) == FilterConfig()
    assert filter_config_from_dict({"adaptive": None, "motion": MotionNoise(0.3)}) == FilterConfig(
        motion=MotionNoise(0.3))
    assert data["motion"] == {"trans_per_m": 0.2, "rot_floor": 0.01}  # the caller's dict is left alone


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"particle": 5, "colour": 1},
         ("filter config: unknown field(s) colour, particle; expected some of adaptive, annealing, covariance_scale, motion, motion_adaptation, "
         "particles, points, regeneration_sigma, resampling, seed, sensor, state")),
        ({"motion": {"trans": 0.1}}, "motion: unknown field(s) trans; expected some of rot_floor, rot_per_m, "),
        ({"sensor": {"radius": "far"}}, "sensor.radius: expected a finite number, got 'far'"),
        ({"adaptive": {"bins": 3}}, "adaptive: unknown field(s) bins; expected some of bin_angle, bin_xy, "),
        ({"adaptive": {"min_particles": 100, "max_particles": 10}}, "particles: expected 4 <= min_particles"),
    ],
)
def test_filter_config_from_dict_names_the_bad_field(data, message):
    with pytest.raises(ConfigError) as info:
        filter_config_from_dict(data)
    assert str(info.value).startswith(message), str(info.value)


def test_filter_config_from_dict_turns_a_type_error_into_a_config_error(monkeypatch):
    """A dataclass refusing its values with TypeError or ValueError (rather than ConfigError) still
    comes out as a ConfigError naming what was read."""
    def refuse(self):
        raise ValueError("no such thing")

    monkeypatch.setattr(KLDConfig, "__post_init__", refuse)
    with pytest.raises(ConfigError, match=r"^adaptive: no such thing$"):
        filter_config_from_dict({"adaptive": {"max_particles": 10}})
    monkeypatch.setattr(FilterConfig, "__post_init__", lambda self: (_ for _ in ()).throw(TypeError("bad")))
    with pytest.raises(ConfigError, match=r"^filter config: bad$"):
        filter_config_from_dict({"points": 3})


# -- initial distributions and replacing particles: the states they leave ------------------------------

def one_point_filter(**fields) -> ParticleFilter:
    return ParticleFilter(build_index("grid", ONE_POINT, 0.1), np.eye(4), FilterConfig(**fields))


@pytest.mark.parametrize("state", ["planar", "6dof"])
def test_tracking_start_is_the_init_stream_of_the_seed(state):
    """The start's draw is the normal stream keyed (seed, init), scaled per tangent row, around the pose:
    a run is reproducible from its summary's seed alone."""
    n, seed = 30, 11
    mcl = one_point_filter(particles=n, state=state, seed=seed)
    mcl.set_particles(np.tile(mcl.states[:, :1], (1, 50)))  # a recovery grew the set: init keeps the config's n
    T = matrix_from_planar(1.0, -2.0, 0.4)
    sigma = np.array([0.1, 0.2, 0.3] if state == "planar" else [0.1, 0.2, 0.3, 0.01, 0.02, 0.03])
    mcl.init_tracking(T, sigma)
    dim = mcl.config.dim
    noise = generator(seed, 0x1A).normal(size=(dim, n)) * sigma[:, None]
    np.testing.assert_allclose(mcl.states, perturbed_states(state_from_matrix(T, dim), noise), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(mcl.log_weights, np.full(n, -np.log(n)))
    assert mcl.states.dtype == np.float64 and mcl.states.shape == (mcl.config.rows, n)


class Floor:
    """A free space whose draws are recorded: the count asked for and the stream they come from."""

    floor_z = 0.25

    def __init__(self):
        self.asked: list[int] = []
        self.inner = FreeSpace(np.ones((10, 20), bool), np.array([-1.0, 2.0]), 0.1, 0.25)

    def sample(self, n, rng):
        self.asked.append(n)
        return self.inner.sample(n, rng)


@pytest.mark.parametrize("state", ["planar", "6dof"])
def test_global_start_draws_positions_then_yaws_from_the_init_stream(state):
    seed, n = 3, 40
    mcl = one_point_filter(particles=n, state=state, seed=seed)
    floor = Floor()
    mcl.init_global(floor)  # type: ignore[arg-type]
    rng = generator(seed, 0x1A)
    xy = floor.inner.sample(n, rng)
    yaw = rng.uniform(-np.pi, np.pi, n)
    expected = np.vstack([xy.T, yaw]) if state == "planar" else level_states(xy, yaw, 0.25)
    np.testing.assert_array_equal(mcl.states, expected)
    np.testing.assert_array_equal(mcl.log_weights, np.full(n, -np.log(n)))
    assert floor.asked == [n]


def test_global_start_counts_the_config_then_kld_maximum_then_the_argument():
    floor = Floor()
    one_point_filter(particles=12).init_global(floor)  # type: ignore[arg-type]
    adaptive = one_point_filter(particles=12, adaptive=KLDConfig(min_particles=8, max_particles=90))
    adaptive.init_global(floor)  # type: ignore[arg-type]
    assert adaptive.states.shape == (3, 90)
    adaptive.init_global(floor, particles=25)  # type: ignore[arg-type]
    one_point_filter(particles=12).init_global(floor, 17)  # type: ignore[arg-type]
    assert floor.asked == [12, 90, 25, 17]
    np.testing.assert_array_equal(adaptive.log_weights, np.full(25, -np.log(25)))


def test_inject_overwrites_only_the_given_particles_and_resets_weights():
    mcl = one_point_filter(particles=6)
    mcl.set_particles(np.arange(18, dtype=float).reshape(3, 6))
    mcl.log_weights = np.arange(6.0)
    mcl.inject(np.array([[1, 2], [3, 4], [5, 6]]), np.array([4, 1]))
    np.testing.assert_array_equal(mcl.states, [[0, 2, 2, 3, 1, 5], [6, 4, 8, 9, 3, 11], [12, 6, 14, 15, 5, 17]])
    assert mcl.states.dtype == np.float64
    np.testing.assert_array_equal(mcl.log_weights, np.full(6, -np.log(6)))
    with pytest.raises(ConfigError, match=r"^inject: expected states of shape \(3, 2\), got \(3, 3\)$"):
        mcl.inject(np.zeros((3, 3)), np.array([0, 1]))
    with pytest.raises(ConfigError, match=r"^inject: expected states of shape \(3, 1\), got \(2, 1\)$"):
        mcl.inject(np.zeros((2, 1)), np.array([0]))


def test_set_particles_takes_any_count_from_four_as_float_states():
    mcl = one_point_filter(particles=6)
    mcl.set_particles(np.zeros((3, 4), np.int64))  # the smallest set, given as integers
    assert mcl.states.dtype == np.float64 and mcl.states.flags.c_contiguous
    mcl.predict(matrix_from_planar(0.5, 0.0, 0.0))  # float states: the kernel moves them
    assert np.abs(mcl.states[0] - 0.5).max() < 0.1 and np.abs(mcl.states[0] - 0.5).min() > 0.0
    np.testing.assert_array_equal(mcl.log_weights, np.full(4, -np.log(4)))
    mcl.set_particles(np.asfortranarray(np.ones((3, 9))))
    assert mcl.states.flags.c_contiguous and mcl.log_weights.shape == (9,)
    for bad in (np.zeros((3, 3)), np.zeros((4, 8)), np.zeros(12), np.zeros((3, 8, 1))):
        with pytest.raises(ConfigError) as info:
            mcl.set_particles(bad)
        assert str(info.value) == f"set_particles: expected states of shape (3, n >= 4), got {bad.shape}"


# -- the phases of one iteration: the states and weights each leaves --------------------------------

@pytest.mark.parametrize("state", ["planar", "6dof"])
def test_a_new_filter_holds_identity_states_uniform_weights_and_no_history(state):
    mcl = one_point_filter(particles=8, state=state)
    expected = np.zeros((mcl.config.rows, 8))
    if state == "6dof":
        expected[6] = 1.0  # unit quaternions (x, y, z, w)
    np.testing.assert_array_equal(mcl.states, expected)
    np.testing.assert_array_equal(mcl.log_weights, np.full(8, -np.log(8)))
    assert mcl.iteration == 0 and mcl.ess == 8.0 and isinstance(mcl.ess, float)
    assert mcl.timings_ms == {"predict": 0.0, "correct": 0.0, "estimate": 0.0, "resample": 0.0}
    assert mcl.point_log_likelihood is None and mcl.after_step is None
    states, w = mcl.weighted_particles()
    assert states is mcl.states
    mount = ParticleFilter(mcl.index, np.eye(4, dtype=np.int64)).T_base_camera  # a mount given as integers
    assert mount.dtype == np.float64 and mount.flags.c_contiguous
    np.testing.assert_allclose(w, np.full(8, 1 / 8), rtol=1e-15)


def spread_filter(index, T_bc, **fields) -> ParticleFilter:
    """Particles spread around the pose that ``observe(m, matrix_from_planar(0.5, 0.1, 0.05), T_bc)`` saw."""
    mcl = ParticleFilter(index, T_bc, FilterConfig(**fields))
    mcl.init_tracking(matrix_from_planar(0.5, 0.1, 0.05), np.array([0.1, 0.1, 0.1]))
    return mcl


@pytest.mark.parametrize("weighting", ["product", "sum"])
def test_correction_weights_are_the_reference_likelihood_tempered(world, weighting):
    """log w_i = log p(Z | s_i) of the scipy reference, times min(1, effective_points / |Z|) for the
    product (1 for the sum); the per-point log-likelihood divides the product by |Z|."""
    from scipy.spatial import cKDTree

    from rgbd_mcl.studies.baseline import log_likelihood_reference

    m, index, T_bc = world
    sensor = SensorModel(weighting=weighting, effective_points=30.0)
    mcl = spread_filter(index, T_bc, particles=40, points=120, sensor=sensor, seed=2)
    obs = observe(m, matrix_from_planar(0.5, 0.1, 0.05), T_bc, n=120)
    mcl.iteration = 4
    states = mcl.states.copy()
    mcl.correct(obs)
    ref = log_likelihood_reference(m, cKDTree(m.xyz), sensor, T_bc, obs, states)
    scale = 30.0 / 120 if weighting == "product" else 1.0
    np.testing.assert_allclose(mcl.log_weights, ref * scale, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(mcl.point_log_likelihood, ref / 120 if weighting == "product" else ref,
                               rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(mcl.states, states)  # the correction only weighs
    assert np.ptp(mcl.log_weights) > 0.1  # the particles were told apart


def test_correction_uses_the_configured_number_of_points_drawn_per_seed_and_iteration(world):
    from scipy.spatial import cKDTree

    from rgbd_mcl.studies.baseline import log_likelihood_reference

    m, index, T_bc = world
    mcl = spread_filter(index, T_bc, particles=30, points=50, seed=6)
    obs = observe(m, matrix_from_planar(0.5, 0.1, 0.05), T_bc, n=200)
    mcl.iteration = 9
    mcl.correct(obs)
    subset = obs.subset(50, generator(6, 9, 200))
    ref = log_likelihood_reference(m, cKDTree(m.xyz), mcl.config.sensor, T_bc, subset, mcl.states)
    np.testing.assert_allclose(mcl.log_weights, ref * mcl.config.sensor.effective_points / 50, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(mcl.point_log_likelihood, ref / 50, rtol=1e-4, atol=1e-5)
    other = obs.subset(50, generator(6, 10, 200))
    assert not np.array_equal(other.points, subset.points)  # another iteration, another subset


def test_an_empty_observation_changes_nothing(world):
    _, index, T_bc = world
    mcl = spread_filter(index, T_bc, particles=10)
    mcl.log_weights = np.arange(10.0)
    mcl.correct(Observation(np.zeros((0, 3)), np.zeros((0, 3))))
    np.testing.assert_array_equal(mcl.log_weights, np.arange(10.0))
    assert mcl.point_log_likelihood is None


def phases_by_hand(mcl: ParticleFilter, T_u, obs):
    """One iteration from the public phases: what ``step`` must do."""
    mcl.predict(T_u)
    if obs is not None and len(obs):
        mcl.correct(obs)
    result = mcl.estimate()
    weighted = (mcl.states.copy(), normalised_weights(mcl.log_weights))
    ess = effective_sample_size(mcl.log_weights)
    if obs is not None and len(obs):
        mcl.resample()
    mcl.iteration += 1
    return result, weighted, ess


@pytest.mark.parametrize("resampling", ["paper", "systematic"])
def test_step_is_predict_correct_estimate_resample(world, resampling):
    m, index, T_bc = world
    a = spread_filter(index, T_bc, particles=40, points=100, resampling=resampling, seed=3)
    b = spread_filter(index, T_bc, particles=40, points=100, resampling=resampling, seed=3)
    seen = []
    a.after_step = lambda localizer, estimate: seen.append((localizer, estimate, localizer.states.copy()))
    T_u = matrix_from_planar(0.02, 0.0, 0.01)
    empty = Observation(np.zeros((0, 3)), np.zeros((0, 3)))
    for i, obs in enumerate([observe(m, matrix_from_planar(0.52, 0.1, 0.06), T_bc, n=150, seed=1), None,
                             observe(m, matrix_from_planar(0.54, 0.1, 0.07), T_bc, n=150, seed=2), empty,
                             observe(m, matrix_from_planar(0.56, 0.1, 0.08), T_bc, n=1, seed=3)]):  # one point
        result = a.step(T_u, obs)
        expected, (states, w), ess = phases_by_hand(b, T_u, obs)
        np.testing.assert_array_equal(result.state, expected.state)
        np.testing.assert_array_equal(result.covariance, expected.covariance)
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.log_weights, b.log_weights)
        got_states, got_w = a.weighted_particles()
        np.testing.assert_array_equal(got_states, states)  # the set the estimate saw, before resampling
        np.testing.assert_allclose(got_w, w, rtol=1e-12)
        assert a.ess == pytest.approx(ess, rel=1e-12) and a.iteration == i + 1
        if obs is not None and len(obs):
            np.testing.assert_array_equal(a.point_log_likelihood, b.point_log_likelihood)
            assert a.ess < 40.0 - 1e-9  # the weights the estimate saw, not the uniform ones after resampling
        else:
            assert a.point_log_likelihood is None and a.ess == pytest.approx(40.0)
        assert sorted(a.timings_ms) == ["correct", "estimate", "predict", "resample"]
        localizer, estimate, at_hook = seen[-1]
        assert localizer is a and estimate is result
        np.testing.assert_array_equal(at_hook, a.states)  # the hook sees the resampled set
    assert len(seen) == 5


def test_step_reports_each_phase_in_milliseconds(world, monkeypatch):
    """predict, correct, estimate and resample (with the hook) each timed from the clock readings between
    them."""
    import types

    import rgbd_mcl.mcl.filter as filter_module

    m, index, T_bc = world
    mcl = spread_filter(index, T_bc, particles=20, points=50)
    readings = iter([10.0, 10.5, 12.0, 12.25, 15.0])
    monkeypatch.setattr(filter_module, "time", types.SimpleNamespace(perf_counter=lambda: next(readings)))
    mcl.step(matrix_from_planar(0.01, 0.0, 0.0), observe(m, matrix_from_planar(0.5, 0.1, 0.05), T_bc, n=50))
    assert mcl.timings_ms == {"predict": 500.0, "correct": 1500.0, "estimate": 250.0, "resample": 2750.0}


def test_a_hook_may_replace_particles_after_resampling(world):
    m, index, T_bc = world
    mcl = spread_filter(index, T_bc, particles=20, points=100)
    mcl.after_step = lambda localizer, _: localizer.inject(np.zeros((3, 2)), np.array([0, 5]))
    mcl.step(matrix_from_planar(0.01, 0.0, 0.0), observe(m, matrix_from_planar(0.5, 0.1, 0.05), T_bc, n=100))
    np.testing.assert_array_equal(mcl.states[:, [0, 5]], 0.0)
    assert not (mcl.states[:, 1:5] == 0.0).any()
    np.testing.assert_array_equal(mcl.log_weights, np.full(20, -np.log(20)))


@pytest.mark.parametrize("resampling", ["paper", "systematic"])
def test_adaptive_resampling_makes_the_set_kld_asks_for(world, resampling):
    """The paper's scheme draws KLD's bins from its parents (the best half), systematic from the weights;
    the new set keeps the best ``size - size // 2`` (paper) and has uniform weights."""
    _, index, T_bc = world
    kld = KLDConfig(min_particles=10, max_particles=400, keep_share=0.0)
    mcl = spread_filter(index, T_bc, particles=200, resampling=resampling, adaptive=kld, seed=8)
    rng = np.random.default_rng(0)
    mcl.log_weights = rng.normal(0.0, 3.0, 200)
    mcl.iteration = 5
    states, logw = mcl.states.copy(), mcl.log_weights.copy()
    pool = paper_parents(logw)[0] if resampling == "paper" else None
    size = kld_particle_count(states, logw, kld, 8, 5, pool)
    assert 10 < size < 400 and size != 200  # a resize
    mcl.resample()
    assert mcl.states.shape == (3, size)
    np.testing.assert_array_equal(mcl.log_weights, np.full(size, -np.log(size)))
    if resampling == "paper":
        kept = size - size // 2
        np.testing.assert_array_equal(mcl.states[:, :kept], states[:, np.argsort(-logw, kind="stable")[:kept]])
    else:
        assert size != kld_particle_count(states, logw, kld, 8, 5, paper_parents(logw)[0])
