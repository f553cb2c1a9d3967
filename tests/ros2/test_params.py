"""The node's parameters: nav2_amcl's names, types and ranges checked, the unknown named."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.mcl.kld import KLDConfig
from rgbd_mcl.mcl.likelihood import SensorModel
from rgbd_mcl.ros2.params import DYNAMIC, NodeParams, defaults, params_from_values


def test_names_follow_nav2_amcl_and_initial_pose_is_nested() -> None:
    names = set(defaults())
    assert {"min_particles", "max_particles", "alpha1", "alpha4", "update_min_d", "update_min_a",
            "recovery_alpha_slow", "recovery_alpha_fast", "transform_tolerance", "tf_broadcast", "global_frame_id",
            "odom_frame_id", "base_frame_id", "set_initial_pose", "initial_pose.x", "initial_pose.yaw"} <= names
    assert DYNAMIC <= names


def test_values_are_typed_and_ints_stand_for_floats() -> None:
    p = params_from_values({"map": "/m.ply", "transform_tolerance": 1, "initial_pose.yaw": np.pi / 2})
    assert p.transform_tolerance == 1.0 and type(p.transform_tolerance) is float
    T = p.T_map_base_initial()
    np.testing.assert_allclose(T[:3, 0], [0.0, 1.0, 0.0], atol=1e-12)  # yaw 90 deg: x axis along y


@pytest.mark.parametrize(("values", "match"), [
    ({"partikles": 3}, "partikles: unknown"),
    ({"max_particles": "many"}, "max_particles: expected an integer"),
    ({"max_particles": True}, "max_particles: expected an integer"),
    ({"max_particles": 2}, "max_particles: expected a whole number in 4"),
    ({"min_particles": 500}, "min_particles: expected <= max_particles"),
    ({"image_qos": "fast"}, "image_qos"),
    ({"update_min_a": -0.1}, "update_min_a"),
    ({"alpha1": float("nan")}, "alpha1: expected a finite number"),
    ({"threads": 100_000}, "threads"),
    ({"recovery_alpha_fast": 0.1}, "recovery_alpha_slow, recovery_alpha_fast"),
    ({"set_initial_pose": "no"}, "set_initial_pose: expected a boolean"),
    ({"odom_frame_id": "/"}, "odom_frame_id"),
    ({"base_frame_id": "/odom"}, "expected three different frames"),
    ({"max_depth": 0.05}, r"parameter max_depth: expected a value >= 0\.1"),  # every frame without a point
    ({"global_frame_id": " "}, r"global_frame_id: expected a frame name \(no spaces\), got ' '"),  # published as ' '
    ({"base_frame_id": "base link"}, "base_frame_id: expected a frame name"),
    ({"initial_pose.yaw": 1e300}, r"initial_pose\.yaw: expected an angle in -2 pi\.\.2 pi rad"),  # cos(1e300): a yaw
    ({"initial_pose.x": -1e300}, r"initial_pose\.x: expected at most 1e\+08 m from the origin"),
])
def test_bad_values_are_refused_with_the_parameter_named(values, match) -> None:
    with pytest.raises(ConfigError, match=match):
        params_from_values(values)


def test_frame_names_are_taken_as_tf2_names() -> None:
    """ROS 1's "/map" and a stray "map/" are tf2's "map": an initialpose in "map" was refused as not in "/map/"."""
    params = params_from_values({"global_frame_id": "/map/", "odom_frame_id": "/odom"})
    assert (params.global_frame_id, params.odom_frame_id, params.base_frame_id) == ("map", "odom", "base_link")


def test_defaults_are_valid() -> None:
    assert NodeParams().max_particles == NodeParams().min_particles


def test_threads_and_particles_have_the_command_lines_limits(monkeypatch) -> None:
    from rgbd_mcl import _limits
    from rgbd_mcl._limits import max_threads

    assert params_from_values({"threads": max_threads(), "strategy": "pool"}).threads == max_threads()
    # the check every entry point shares (rgbd_mcl.pipeline.config.LocalizerConfig), named as a parameter
    with pytest.raises(ConfigError, match=f"^parameter threads: expected a value >= 1 and <= {max_threads()}, "):
        params_from_values({"threads": max_threads() + 1})
    for name, value in (("index", "kdtree"), ("strategy", "fastest"), ("state", "7dof")):
        with pytest.raises(ConfigError, match=f"^parameter {name}: expected "):
            params_from_values({name: value})
    monkeypatch.setattr(_limits, "_budget", 1 << 20)  # 1 MiB holds a few thousand particles, not 100,000
    with pytest.raises(ConfigError, match="max_particles: expected a whole number in 4"):
        params_from_values({"min_particles": 200, "max_particles": 100_000})


#: What a params file or ``-p name:=value`` can hand the node, as rclpy types them, with the hostile ones.
HOSTILE_VALUES = st.one_of(
    st.booleans(), st.integers(-2**63, 2**63 - 1), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["", "/", "no", "map", "1e400", "1_000", "\x00", "ü" * 300, "fast", "best_effort"]),
    st.text(max_size=20), st.lists(st.integers(-5, 5), max_size=4), st.lists(st.floats(), max_size=3),
    st.lists(st.text(max_size=3), max_size=3),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.one_of(st.sampled_from(list(defaults())), st.text(max_size=12)), HOSTILE_VALUES,
                       max_size=6))
def test_any_parameter_values_end_in_node_params_or_one_named_refusal(values) -> None:
    try:
        params = params_from_values(values)
    except ConfigError as error:
        message = str(error)
        assert "\n" not in message and message.startswith("parameter")
        return
    for f in dataclasses.fields(params):  # what was accepted has the declared type
        assert type(getattr(params, f.name)) is type(f.default), f.name


def test_a_config_file_gives_the_node_what_has_no_parameter(tmp_path) -> None:
    """A calibrated sensor model reaches the node through ``config``; the parameters keep their meaning
    over the file (its particle count here), and a bad file is one line naming the parameter."""
    (tmp_path / "calibrated.yaml").write_text(
        "config:\n  sensor: {map_sigma: 0.011, effective_points: 21.5}\n  motion: {trans_floor: 0.004}\n"
        "  resampling: paper\n  particles: 999\n")
    config = params_from_values({"config": str(tmp_path / "calibrated.yaml"), "alpha3": 0.2}).localizer_config()
    assert (config.filter.sensor.map_sigma, config.filter.sensor.effective_points) == (0.011, 21.5)
    assert config.filter.resampling == "paper" and config.filter.particles == NodeParams().max_particles
    assert (config.filter.motion.trans_floor, config.filter.motion.trans_per_m) == (0.004, 0.2)
    assert NodeParams().localizer_config().filter.sensor == SensorModel()
    (tmp_path / "bad.yaml").write_text("sensor: {radius: wide}\n")
    with pytest.raises(ConfigError, match=r"^parameter config: .*bad.yaml: config.sensor.radius: expected a number"):
        params_from_values({"config": str(tmp_path / "bad.yaml")})


def test_a_run_configuration_becomes_the_nodes_params_file_and_back(tmp_path, capsys) -> None:
    """`rgbd-mcl ros2 params SUMMARY -o FILE`: the node those parameters configure localizes as the run's
    configuration says (NodeParams.localizer_config of the file's parameters is that LocalizerConfig)."""
    import json

    import yaml

    from rgbd_mcl.cli import main
    from rgbd_mcl.mcl.filter import FilterConfig
    from rgbd_mcl.mcl.motion import MotionNoise
    from rgbd_mcl.mcl.recovery import RecoveryConfig
    from rgbd_mcl.pipeline.config import LocalizerConfig, to_document

    config = LocalizerConfig(FilterConfig(particles=300, points=250, state="6dof", seed=7, resampling="paper",
                                          motion=MotionNoise(trans_per_m=0.08, rot_floor=0.004),
                                          sensor=SensorModel(map_sigma=0.011), covariance_scale=0.45,
                                          regeneration_sigma=(0.002, 0.002, 0.001)),
                             index="lookup", strategy="pool", threads=2, max_depth=3.5,
                             recovery=RecoveryConfig(alpha_slow=0.02, alpha_fast=0.4))
    (tmp_path / "summary.json").write_text(json.dumps({"status": "done", "config": to_document(config)}))
    assert main(["ros2", "params", str(tmp_path / "summary.json"), "-o", str(tmp_path / "p.yaml")]) == 0
    assert "not carried" not in capsys.readouterr().out
    values = yaml.safe_load((tmp_path / "p.yaml").read_text())["rgbd_mcl"]["ros__parameters"]
    assert params_from_values(values).localizer_config() == config
    assert main(["ros2", "params", str(tmp_path / "summary.json"), "-o", str(tmp_path / "p.yaml")]) == 2  # never over it
    # what the node's parameters cannot hold is said, not dropped in silence
    wide = LocalizerConfig(FilterConfig(adaptive=KLDConfig(100, 5000, epsilon=0.1)),
                           recovery=RecoveryConfig(threshold=0.5))
    (tmp_path / "wide.json").write_text(json.dumps({"config": to_document(wide)}))
    assert main(["ros2", "params", str(tmp_path / "wide.json"), "-o", str(tmp_path / "w.yaml")]) == 0
    said = capsys.readouterr().out
    assert "not carried: adaptive" in said and "not carried: particles" in said and "not carried: recovery" in said
    # a params file is YAML whatever its name; one given back as the configuration is named for what it is
    assert main(["ros2", "params", str(tmp_path / "summary.json"), "-o", str(tmp_path / "p.json")]) == 2
    assert "-o " + str(tmp_path / "p.json") + ": expected a .yaml or .yml name" in capsys.readouterr().err
    assert not (tmp_path / "p.json").exists()
    assert main(["ros2", "params", str(tmp_path / "p.yaml"), "-o", str(tmp_path / "again.yaml")]) == 2
    assert "p.yaml: already a params file" in capsys.readouterr().err
