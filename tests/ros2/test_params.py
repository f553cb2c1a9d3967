"""The node's parameters from a ROS 2 params file: names as the command line's, types checked, the
unknown or ill-typed named."""

from __future__ import annotations

import pytest

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.ros2.params import NodeParams, read_params


def test_a_params_file_sets_what_it_names_and_overrides_win(tmp_path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("rgbd_mcl:\n  ros__parameters:\n    map: /maps/a.ply\n    particles: 300\n"
                    "    transform_tolerance: 1\n    global_localization: true\n")
    p = read_params(path, particles=None, map="/maps/b.ply")
    assert (p.map, p.particles, p.transform_tolerance, p.global_localization) == ("/maps/b.ply", 300, 1.0, True)
    assert p.points == NodeParams().points
    wildcard = tmp_path / "w.yaml"
    wildcard.write_text("/**:\n  ros__parameters:\n    points: 120\n")
    assert read_params(wildcard).points == 120


@pytest.mark.parametrize(("text", "match"), [
    ("rgbd_mcl:\n  ros__parameters:\n    partikles: 3\n", "unknown parameter.*partikles"),
    ("rgbd_mcl:\n  ros__parameters:\n    particles: many\n", "particles: expected int"),
    ("rgbd_mcl:\n  ros__parameters:\n    particles: true\n", "particles: expected int"),
    ("rgbd_mcl:\n  ros__parameters:\n    particles: 0\n", "particles"),
    ("rgbd_mcl:\n  ros__parameters:\n    image_qos: fast\n", "image_qos"),
    ("other_node:\n  ros__parameters: {}\n", "rgbd_mcl"),
    ("- 1\n- 2\n", "mapping"),
    ("rgbd_mcl: [\n", "cannot read"),
])
def test_bad_params_files_name_the_key(tmp_path, text: str, match: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        read_params(path)
