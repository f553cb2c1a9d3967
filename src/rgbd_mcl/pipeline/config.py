"""Filter configuration files: YAML or JSON, one schema, checked key by key.

The schema is the ``config`` section of every run's summary.json (FilterConfig, with ``motion`` and
``sensor`` as MotionNoise and SensorModel fields), so a run's summary.json is itself a valid file and
``rgbd-mcl localize --config results/latest/summary.json`` repeats its filter. Missing keys keep their
defaults. Errors name the file and the key: ``run.yaml: config.sensor.radius: expected a number, got 'x'``.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rgbd_mcl._limits import read_regular_file
from rgbd_mcl._validate import shown
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.mcl.filter import FilterConfig, filter_config_from_dict
from rgbd_mcl.mcl.likelihood import SensorModel
from rgbd_mcl.mcl.motion import MotionNoise

#: Nested sections and the dataclass each stands for.
SECTIONS: dict[str, Any] = {"motion": MotionNoise, "sensor": SensorModel}
YAML_SUFFIXES = (".yaml", ".yml")
#: Largest --config file: a summary.json is a few kilobytes.
CONFIG_LIMIT = 16 << 20
#: Deepest nesting of a configuration document (a summary.json's is 4).
MAX_NESTING = 16


def nesting(data: Any) -> int:
    """Levels of lists and mappings in a parsed document (0 for a scalar), without recursion."""
    deepest, stack = 0, [(data, 0)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, Mapping | list):
            deepest = max(deepest, depth + 1)
            if depth + 1 <= MAX_NESTING:  # deeper is refused anyway: no need to walk it
                stack.extend((child, depth + 1) for child in (node.values() if isinstance(node, Mapping) else node))
    return deepest


def load_config_document(
    path: str | os.PathLike[str], option: str = "--config", *, yaml_only: bool = False
) -> Mapping[str, Any]:
    """The whole --config document (YAML for .yaml/.yml or ``yaml_only``, else JSON) as a mapping, read
    with a size bound (a FIFO or /dev/zero is refused, not read forever): a summary.json's ``inputs`` are
    in it too. ``option`` names the file in messages."""
    path = Path(path)
    where = f"{option} {path}"
    try:
        text = read_regular_file(path, CONFIG_LIMIT).decode("utf-8")
    except FileNotFoundError as e:
        raise ConfigError(f"{where}: no such configuration file") from e
    except (OSError, ValueError) as e:  # LimitError and UTF-8 errors are ValueErrors
        raise ConfigError(f"{where}: cannot read the configuration: {getattr(e, 'strerror', None) or e}") from e
    too_deep = f"{where}: the document is nested more than {MAX_NESTING} levels; a configuration has 4"
    if yaml_only or path.suffix.lower() in YAML_SUFFIXES:
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise ConfigError(f"{where}: not valid YAML: {e}") from e
        except RecursionError as e:
            raise ConfigError(too_deep) from e
    else:
        try:
            data = json.loads(text)
        except RecursionError as e:
            raise ConfigError(too_deep) from e
        except ValueError as e:
            raise ConfigError(f"{where}: not valid JSON ({e}); YAML files need a .yaml or .yml name") from e
    if nesting(data) > MAX_NESTING:
        raise ConfigError(too_deep)
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a JSON object (or YAML mapping), found {type(data).__name__}")
    return data


def read_config_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The filter configuration of a YAML or JSON file, or of a summary.json's ``config``."""
    config = load_config_document(path)
    config = config.get("config", config)
    if not isinstance(config, Mapping):
        raise ConfigError(f'--config {path}: "config" must be an object of filter fields, found {config!r}')
    check_config(config, f"{path}: config")
    return dict(config)


def _expected(default: Any, value: Any) -> str | None:
    """What ``value`` should have been, judged by the field's default; None when it fits."""
    if isinstance(default, bool):
        return None if isinstance(value, bool) else "true or false"
    if isinstance(default, int):
        return None if isinstance(value, int) and not isinstance(value, bool) else "a whole number"
    if isinstance(default, float):
        return None if isinstance(value, int | float) and not isinstance(value, bool) else "a number"
    if isinstance(default, str):
        return None if isinstance(value, str) else "text"
    if isinstance(default, tuple):
        ok = isinstance(value, list | tuple) and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        return None if ok else "a list of numbers"
    return None


def check_config(data: Mapping[str, Any], where: str = "config", cls: Any = FilterConfig) -> None:
    """Raise ConfigError naming ``where.key`` for an unknown key or a value of the wrong kind."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    defaults = cls()
    for key, value in data.items():
        if key not in fields:
            raise ConfigError(f"{where}.{shown(key)}: unknown key; expected one of {', '.join(sorted(fields))}")
        if cls is FilterConfig and key in SECTIONS:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{where}.{key}: expected a mapping of {SECTIONS[key].__name__} fields")
            check_config(value, f"{where}.{key}", SECTIONS[key])
            continue
        expected = _expected(getattr(defaults, key), value)
        if expected is not None:
            raise ConfigError(f"{where}.{key}: expected {expected}, got {value!r}")


def filter_config_from_file(path: str | os.PathLike[str]) -> FilterConfig:
    """A FilterConfig from a configuration file (see the module docstring)."""
    data = read_config_file(path)
    try:
        return filter_config_from_dict(data)
    except ConfigError as e:  # range checks (particles >= 4, ...) name the key already
        raise ConfigError(f"{path}: config.{str(e).removeprefix('filter config: ')}") from e
