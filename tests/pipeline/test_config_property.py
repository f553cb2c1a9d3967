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
from rgbd_mcl.pipeline.config import MAX_NESTING, LocalizerConfig, localizer_config_from_file, to_document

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
