"""Configuration files fuzzed: random documents, and mutations of a real one, end in a ConfigError naming
the file, or in a LocalizerConfig, never in another exception."""

import json
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.mcl.recovery import RecoveryConfig
from rgbd_mcl.pipeline.config import (
    MAX_NESTING,
    MAX_VALUES,
    LocalizerConfig,
    localizer_config_from_file,
    to_document,
)

KEYS = ["particles", "points", "state", "resampling", "seed", "motion", "sensor", "adaptive",
        "motion_adaptation", "regeneration_sigma", "config", "radius", "trans_per_m", "threshold", "weighting",
        "use_color", "max_particles", "x", "index", "strategy", "threads", "max_depth", "recovery", "warmup",
        "global_particles", "alpha_slow"]
scalars = st.one_of(st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(allow_nan=True),
                    st.text(max_size=8), st.sampled_from(["no", "yes", "on", "1e400", "1_05.3", "planar", "6dof"]))
documents = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(KEYS), inner, max_size=5)), max_leaves=25)


def load(tmp_path: Path, name: str, text: str) -> LocalizerConfig | None:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    try:
        return localizer_config_from_file(path)
    except ConfigError as e:
        assert name in str(e) and "\n" not in str(e), str(e)
        return None


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(document=documents, as_yaml=st.booleans())
def test_random_documents_end_in_a_config_or_a_config_error(tmp_path, document, as_yaml):
    text = yaml.safe_dump(document) if as_yaml else json.dumps(document)
    load(tmp_path, "fuzz.yaml" if as_yaml else "fuzz.json", text)


SUMMARY_CONFIG = json.dumps({"config": to_document(LocalizerConfig(recovery=RecoveryConfig(), max_depth=3.0))})


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=st.lists(st.tuples(st.integers(0, len(SUMMARY_CONFIG) - 1), st.sampled_from(
    ['"', "{", "}", "[", "]", ",", ":", "-", "0", "9", "e", "null", "true", " ", "\\", "\x00"])), min_size=1, max_size=6))
def test_mutated_summaries_end_in_a_config_or_a_config_error(tmp_path, edits):
    text = SUMMARY_CONFIG
    for at, piece in edits:
        text = text[:at] + piece + text[at + 1:]
    load(tmp_path, "summary.json", text)


@pytest.mark.parametrize("name, text", [
    ("deep.json", "[" * 100_000 + "]" * 100_000),
    ("deep.json", '{"config": ' * 5000 + "{}" + "}" * 5000),
    ("deep.yaml", "[" * 100_000 + "]" * 100_000),
    ("deep.yaml", "".join(" " * i + "a:\n" for i in range(3000))),
])
def test_deep_nesting_is_refused_by_name(tmp_path, name, text):
    (tmp_path / name).write_text(text)
    with pytest.raises(ConfigError, match=f"nested more than {MAX_NESTING} levels"):
        localizer_config_from_file(tmp_path / name)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(levels=st.integers(1, 9), width=st.integers(2, 10), section=st.sampled_from(["sensor", "recovery", "x"]))
def test_aliases_count_each_time_they_are_used(tmp_path, levels, width, section):
    # "billion laughs": each level's list holds the one below `width` times, so the last stands for
    # width**levels values in a file of a few hundred bytes; walking them all would take hours
    lines = ["l0: &l0 [" + ", ".join(["x"] * width) + "]"]
    lines += [f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]" for i in range(1, levels)]
    lines.append(f"{section}: *l{levels - 1}")
    path = tmp_path / "aliases.yaml"
    path.write_text("\n".join(lines) + "\n")
    values = sum(width**i for i in range(1, levels + 1)) * 2  # a rough count: at least the last list's leaves
    with pytest.raises(ConfigError) as refused:
        localizer_config_from_file(path)
    if width**levels > MAX_VALUES:
        assert f"more than {MAX_VALUES:,} values" in str(refused.value)
    elif values < MAX_VALUES // 2:
        assert "unknown key" in str(refused.value)  # read whole, then refused for what it says


@pytest.mark.parametrize("name, text, key", [
    ("twice.yaml", "particles: 200\npoints: 100\nparticles: 300\n", "particles"),
    ("twice.yaml", "sensor:\n  map_sigma: 0.02\n  map_sigma: 0.03\n", "map_sigma"),
    ("twice.yaml", "sensor: {k: 5, k: 6}\n", "k"),
    ("twice.json", '{"particles": 200, "particles": 300}', "particles"),
    ("twice.json", '{"config": {"motion": {"trans_per_m": 0.1, "trans_per_m": 0.2}}}', "trans_per_m"),
])
def test_a_key_given_twice_is_refused_by_name(tmp_path, name, text, key):
    # YAML 1.2 and JSON (RFC 8259) leave a repeated key's meaning undefined; PyYAML and json keep the
    # last, so the first value was dropped without a word
    (tmp_path / name).write_text(text)
    with pytest.raises(ConfigError, match=f"key '{key}' given twice"):
        localizer_config_from_file(tmp_path / name)


def test_a_merge_key_may_be_overridden(tmp_path):
    # YAML's "<<" merges a mapping whose keys the mapping itself may then set again: not a repeat
    path = tmp_path / "merge.yaml"
    path.write_text("sensor: &base {map_sigma: 0.02, sigma_color: 0.2}\nmotion_adaptation: null\n"
                    "recovery: {<<: {alpha_slow: 0.001, alpha_fast: 0.1}, alpha_fast: 0.2}\n")
    config = localizer_config_from_file(path)
    assert config.filter.sensor.map_sigma == 0.02 and config.recovery.alpha_fast == 0.2
