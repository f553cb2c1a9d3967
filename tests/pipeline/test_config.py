"""Configuration files: YAML or JSON, the summary.json ``config`` schema, errors naming the key."""

from __future__ import annotations

import dataclasses
import json
import re

import pytest
import yaml

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.pipeline.config import filter_config_from_file, read_config_file


def test_yaml_and_json_give_the_same_config(tmp_path) -> None:
    data = {"particles": 300, "state": "6dof", "sensor": {"radius": 0.06, "use_color": False},
            "regeneration_sigma": [0.02, 0.02, 0.01]}
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(data))
    (tmp_path / "run.json").write_text(json.dumps({"config": data, "ate_rmse_m": 0.1}))  # a summary.json
    a, b = filter_config_from_file(tmp_path / "run.yaml"), filter_config_from_file(tmp_path / "run.json")
    assert a == b and a.particles == 300 and a.sensor.radius == 0.06 and not a.sensor.use_color
    assert a.motion == FilterConfig().motion  # missing keys keep their defaults
    # the summary's config section round-trips
    (tmp_path / "back.yaml").write_text(yaml.safe_dump(json.loads(json.dumps(dataclasses.asdict(a)))))
    assert filter_config_from_file(tmp_path / "back.yaml") == a


@pytest.mark.parametrize(("text", "message"), [
    ("particles: lots\n", "run.yaml: config.particles: expected a whole number, got 'lots'"),
    ("particles: 2\n", "run.yaml: config.particles: expected a value >= 4"),
    ("partcles: 200\n", "run.yaml: config.partcles: unknown key"),
    ("sensor:\n  radius: wide\n", "run.yaml: config.sensor.radius: expected a number, got 'wide'"),
    ("sensor:\n  use_color: 1\n", "config.sensor.use_color: expected true or false"),
    ("motion: 3\n", "config.motion: expected a mapping"),
    ("state: 7dof\n", "config.state: expected 'planar' or '6dof'"),
    ("[1, 2]\n", "expected a JSON object (or YAML mapping)"),
    ("particles: [unclosed\n", "not valid YAML"),
])
def test_errors_name_the_file_and_the_key(tmp_path, text: str, message: str) -> None:
    (tmp_path / "run.yaml").write_text(text)
    with pytest.raises(ConfigError) as info:
        filter_config_from_file(tmp_path / "run.yaml")
    assert message in str(info.value)


def test_an_empty_file_is_the_defaults(tmp_path) -> None:
    (tmp_path / "empty.yml").write_text("")
    assert read_config_file(tmp_path / "empty.yml") == {}
    assert filter_config_from_file(tmp_path / "empty.yml") == FilterConfig()


def test_the_readme_example_is_a_valid_file(tmp_path) -> None:
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    (block,) = [b for b in re.findall(r"```yaml\n(.*?)```", readme, flags=re.DOTALL) if "ros__parameters" not in b]
    (tmp_path / "run.yaml").write_text(block)
    config = filter_config_from_file(tmp_path / "run.yaml")
    assert config.state == "6dof" and config.particles == 400
    assert dataclasses.asdict(config)["sensor"] == yaml.safe_load(block)["sensor"] | {
        k: v for k, v in dataclasses.asdict(config)["sensor"].items() if k not in yaml.safe_load(block)["sensor"]}
