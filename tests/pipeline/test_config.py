"""Configuration files: YAML or JSON, the summary.json ``config`` schema, errors naming the key."""

from __future__ import annotations

import dataclasses
import json
import re

import pytest
import yaml

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.mcl.filter import FilterConfig
from rgbd_mcl.mcl.recovery import RecoveryConfig
from rgbd_mcl.pipeline.config import (
    LocalizerConfig,
    localizer_config_from_file,
    read_config_file,
    to_document,
)


def test_yaml_and_json_give_the_same_config(tmp_path) -> None:
    data = {"particles": 300, "state": "6dof", "sensor": {"radius": 0.06, "use_color": False},
            "regeneration_sigma": [0.02, 0.02, 0.01], "index": "lookup", "strategy": "pool", "threads": 2,
            "max_depth": 3.5,
            "recovery": {"global_particles": 2000, "regeneration_sigma": None}}
    (tmp_path / "run.yaml").write_text(yaml.safe_dump(data))
    (tmp_path / "run.json").write_text(json.dumps({"config": data, "ate_rmse_m": 0.1}))  # a summary.json
    a, b = localizer_config_from_file(tmp_path / "run.yaml"), localizer_config_from_file(tmp_path / "run.json")
    (tmp_path / "bom.json").write_bytes(b"\xef\xbb\xbf" + (tmp_path / "run.json").read_bytes())  # json.loads refused it
    assert localizer_config_from_file(tmp_path / "bom.json") == b
    assert a == b and a.filter.particles == 300 and a.filter.sensor.radius == 0.06 and not a.filter.sensor.use_color
    assert (a.index, a.strategy, a.threads, a.max_depth) == ("lookup", "pool", 2, 3.5)
    assert a.recovery == RecoveryConfig(global_particles=2000, regeneration_sigma=None)
    assert a.filter.motion == FilterConfig().motion  # missing keys keep their defaults
    # the summary's config section round-trips, through JSON as a summary.json holds it
    (tmp_path / "back.yaml").write_text(yaml.safe_dump(json.loads(json.dumps(to_document(a)))))
    assert localizer_config_from_file(tmp_path / "back.yaml") == a


@pytest.mark.parametrize(("text", "message"), [
    ("particles: lots\n", "run.yaml: config.particles: expected a whole number, got 'lots'"),
    ("particles: 2\n", "run.yaml: config.particles: expected a value >= 4"),
    ("partcles: 200\n", "run.yaml: config.partcles: unknown key"),
    ("sensor:\n  radius: wide\n", "run.yaml: config.sensor.radius: expected a number, got 'wide'"),
    ("sensor:\n  use_color: 1\n", "config.sensor.use_color: expected true or false"),
    ("motion: 3\n", "config.motion: expected a mapping"),
    ("state: 7dof\n", "config.state: expected 'planar' or '6dof'"),
    ("[1, 2]\n", "expected a JSON object (or YAML mapping)"),
    ("index: kdtree\n", "run.yaml: config.index: expected one of grid, octree, lookup, field, got 'kdtree'"),
    ("threads: 1.5\n", "run.yaml: config.threads: expected a whole number, got 1.5"),
    ("threads: 100000\n", "run.yaml: config.threads: expected a value >= 1 and <="),
    ("max_depth: -2\n", "run.yaml: config.max_depth: expected a value >= 0.1 and <= 1000, got -2"),
    ("max_depth: far\n", "run.yaml: config.max_depth: expected a number, got 'far'"),
    ("strategy: gpu\n", "run.yaml: config.strategy: expected one of serial, create-join, pool, prange, cuda"),
    ("recovery: yes\n", "run.yaml: config.recovery: expected a mapping of RecoveryConfig fields or null"),
    ("recovery:\n  warmup: -1\n", "run.yaml: config.recovery.warmup: expected a value >= 0"),
    ("recovery:\n  patience: 2.5\n", "run.yaml: config.recovery.patience: expected a whole number, got 2.5"),
    ("recovery:\n  global_particles: 2\n", "run.yaml: config.recovery.global_particles: expected a value >= 4"),
    ("recovery:\n  alpha: 0.1\n", "run.yaml: config.recovery.alpha: unknown key"),
    # YAML 1.2's scalars, not PyYAML's 1.1 ones (105.3, false, 8 and 90 before)
    ("sensor:\n  radius: 1_05.3\n", "run.yaml: config.sensor.radius: expected a number, got '1_05.3'"),
    ("sensor:\n  use_color: no\n", "run.yaml: config.sensor.use_color: expected true or false, got 'no'"),
    ("sensor:\n  radius: 1:30\n", "run.yaml: config.sensor.radius: expected a number, got '1:30'"),
    ("adaptive:\n  max_particles: 99999999999\n", "run.yaml: config.adaptive.max_particles: expected a value >= 4"),
    ("adaptive:\n  bin_xy: 1e-300\n", "run.yaml: config.adaptive.bin_xy: expected a value >= 0.001 and <= 100"),
    ("adaptive:\n  epsilon: x\n", "run.yaml: config.adaptive.epsilon: expected a finite number, got 'x'"),
    ("particles: [unclosed\n", "not valid YAML"),
])
def test_errors_name_the_file_and_the_key(tmp_path, text: str, message: str) -> None:
    (tmp_path / "run.yaml").write_text(text)
    with pytest.raises(ConfigError) as info:
        localizer_config_from_file(tmp_path / "run.yaml")
    assert message in str(info.value)


def test_yaml_numbers_are_read_as_yaml_1_2_writes_them(tmp_path) -> None:
    """1e-3 is a float (PyYAML's YAML 1.1 reads it as text, so max_depth: 1e-3 was refused), 010 is ten."""
    (tmp_path / "run.yaml").write_text("max_depth: 2e0\npoints: 010\nsensor: {map_sigma: 5e-3, use_color: False}\n")
    config = localizer_config_from_file(tmp_path / "run.yaml")
    assert (config.max_depth, config.filter.points) == (2.0, 10)
    assert config.filter.sensor.map_sigma == 0.005 and not config.filter.sensor.use_color


def test_a_params_file_given_as_a_configuration_is_named_for_what_it_is(tmp_path) -> None:
    (tmp_path / "p.yaml").write_text("rgbd_mcl:\n  ros__parameters:\n    max_particles: 300\n")
    with pytest.raises(ConfigError, match=r"p\.yaml: already a params file; give it to the node as it is"):
        read_config_file(tmp_path / "p.yaml")  # said "config.rgbd_mcl: unknown key"


@pytest.mark.parametrize(("name", "text"), [("empty.yml", ""), ("comments.yaml", "# sensor: {}\n"),
                                          ("null.yaml", "null\n"), ("null.json", "null")])
def test_an_empty_file_is_refused_and_an_empty_mapping_is_the_defaults(tmp_path, name: str, text: str) -> None:
    """An empty file (a truncated copy, a calibration not yet written) ran on the defaults without a word."""
    (tmp_path / name).write_text(text)
    with pytest.raises(ConfigError, match=rf"{name}: empty \(no configuration keys\); expected a YAML mapping"):
        localizer_config_from_file(tmp_path / name)
    (tmp_path / "defaults.yaml").write_text("{}\n")
    assert localizer_config_from_file(tmp_path / "defaults.yaml") == LocalizerConfig()


def test_the_readme_example_is_a_valid_file(tmp_path) -> None:
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    (block,) = [b for b in re.findall(r"```yaml\n(.*?)```", readme, flags=re.DOTALL) if "ros__parameters" not in b]
    (tmp_path / "run.yaml").write_text(block)
    config = localizer_config_from_file(tmp_path / "run.yaml").filter
    assert config.state == "6dof" and config.particles == 400
    assert dataclasses.asdict(config)["sensor"] == yaml.safe_load(block)["sensor"] | {
        k: v for k, v in dataclasses.asdict(config)["sensor"].items() if k not in yaml.safe_load(block)["sensor"]}
