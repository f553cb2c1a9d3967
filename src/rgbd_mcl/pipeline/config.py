"""The localizer's configuration: one object (LocalizerConfig) that every entry point builds, and one
document for it, YAML or JSON, checked key by key.

``localize``'s and ``demo``'s options, a configuration file, the ``config`` of a run's summary.json and the
node's ROS parameters (rgbd_mcl.ros2.params) all end in a LocalizerConfig; ``to_document`` writes it as a
summary's ``config`` and ``localizer_config_from_document`` reads one back, so a run's summary.json is
itself a valid file and ``rgbd-mcl localize --config results/latest/summary.json`` repeats the run's
filter, index, execution and depth limit. The document is flat: FilterConfig's fields (``motion``,
``sensor``, ``adaptive`` and ``motion_adaptation`` as mappings of their fields) beside ``index``,
``strategy``, ``threads``, ``max_depth`` and ``recovery``. Missing keys keep their defaults. Errors name
the file and the key: ``run.yaml: config.sensor.radius: expected a number, got 'x'``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rgbd_mcl._limits import MAX_DEPTH_LIMIT_M, MIN_DEPTH_LIMIT_M, max_threads, read_regular_file
from rgbd_mcl._validate import check_field_types, check_range, shown
from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.index import INDEX_NAMES
from rgbd_mcl.mcl.executor import Executor
from rgbd_mcl.mcl.filter import FilterConfig, filter_config_from_dict
from rgbd_mcl.mcl.likelihood import SensorModel
from rgbd_mcl.mcl.localizer import Localizer
from rgbd_mcl.mcl.motion import MotionNoise
from rgbd_mcl.mcl.recovery import RecoveryConfig
from rgbd_mcl.parallel import DEVICE_STRATEGY_NAMES, STRATEGY_NAMES


@dataclass(frozen=True)
class LocalizerConfig:
    """How a run localizes, whichever entry point starts it; lengths in metres."""

    filter: FilterConfig = field(default_factory=FilterConfig)
    #: the likelihood's neighbour index (rgbd_mcl.map.index: grid, octree, lookup, field)
    index: str = "grid"
    #: how each phase's particles are split (rgbd_mcl.parallel: serial, create-join, pool, prange; cuda) ...
    strategy: str = "serial"
    #: ... over this many threads
    threads: int = 1
    #: depth readings beyond this are ignored; None: no limit
    max_depth: float | None = None
    #: failure recovery (augmented MCL, rgbd_mcl.mcl.recovery); None: off
    recovery: RecoveryConfig | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.filter, FilterConfig):
            raise ConfigError(f"filter: expected a FilterConfig, got {type(self.filter).__name__}")
        check_field_types(self, "config")
        if self.index not in INDEX_NAMES:
            raise ConfigError(f"index: expected one of {', '.join(INDEX_NAMES)}, got {self.index!r}")
        strategies = STRATEGY_NAMES + DEVICE_STRATEGY_NAMES
        if self.strategy not in strategies:
            raise ConfigError(f"strategy: expected one of {', '.join(strategies)}, got {self.strategy!r}")
        check_range("threads", self.threads, 1, max_threads())
        if self.strategy == "serial" and self.threads > 1:  # asked for threads, ran on one without a word
            raise ConfigError(f"threads: {self.threads} with strategy serial, which runs on one thread; expected "
                              f"threads 1 or a parallel strategy ({', '.join(STRATEGY_NAMES[1:])})")
        depth = self.max_depth
        if depth is not None:
            if isinstance(depth, bool) or not isinstance(depth, int | float) or not math.isfinite(depth):
                raise ConfigError(f"max_depth: expected a number, got {depth!r}")
            check_range("max_depth", depth, MIN_DEPTH_LIMIT_M, MAX_DEPTH_LIMIT_M)
        if self.recovery is not None and not isinstance(self.recovery, RecoveryConfig):
            raise ConfigError(f"recovery: expected a RecoveryConfig or None, got {type(self.recovery).__name__}")


#: The document's keys beside FilterConfig's fields.
LOCALIZER_KEYS = tuple(f.name for f in dataclasses.fields(LocalizerConfig) if f.name != "filter")


def to_document(config: LocalizerConfig) -> dict[str, Any]:
    """The document of ``config`` (a summary's ``config``): plain values, read back by
    localizer_config_from_document to an equal LocalizerConfig."""
    document = dataclasses.asdict(config)
    return {**document.pop("filter"), **document}


def localizer_config_from_document(data: Mapping[str, Any], where: str = "config") -> LocalizerConfig:
    """The LocalizerConfig a document describes; every key and value is checked, and an error names
    ``where.key``."""
    check_config(data, where)
    values = {k: data[k] for k in LOCALIZER_KEYS if k in data}
    try:
        recovery = values.get("recovery")
        if isinstance(recovery, Mapping):  # a JSON list of sigmas is a tuple in the dataclass, as the filter's
            sigma = recovery.get("regeneration_sigma")
            values["recovery"] = RecoveryConfig(**{**recovery, **(
                {"regeneration_sigma": tuple(sigma)} if isinstance(sigma, list) else {})})
        return LocalizerConfig(filter=filter_config_from_dict({k: v for k, v in data.items() if k not in values}),
                               **values)
    except ConfigError as e:  # range checks (particles >= 4, ...) name the key already
        said = str(e).removeprefix("filter config: ").removeprefix("config.")
        raise ConfigError(f"{where}.{said}") from e


def build_localizer(config: LocalizerConfig, point_map: Any, intrinsics: Any, T_base_camera: Any,
                    executor: Executor, **options: Any) -> Localizer:
    """The Localizer ``config`` describes, on ``executor`` (made by the caller, who closes it:
    ``rgbd_mcl.parallel.make_executor(config.strategy, config.threads)``); ``options`` are Localizer's
    per-recording ones (min_points, oversample, deadline, depth_scale)."""
    return Localizer(point_map, intrinsics, T_base_camera, config.filter, index=config.index, executor=executor,
                     recovery=config.recovery, max_depth=config.max_depth, **options)


#: Nested sections and the dataclass each stands for.
SECTIONS: dict[str, Any] = {"motion": MotionNoise, "sensor": SensorModel}
YAML_SUFFIXES = (".yaml", ".yml")
#: Largest --config file: a summary.json is a few kilobytes.
CONFIG_LIMIT = 16 << 20
#: Deepest nesting of a configuration document (a summary.json's is 4).
MAX_NESTING = 16
#: Most lists, mappings and scalars in one: a summary.json holds about 200; YAML's aliases can make a
#: small file stand for billions (each alias expands to its anchor's whole value).
MAX_VALUES = 100_000


def document_size(data: Any) -> tuple[int, int]:
    """Levels of lists and mappings in a parsed document (0 for a scalar) and how many values it holds,
    aliases counted each time they are used; walked without recursion, and not past MAX_NESTING levels
    or MAX_VALUES values (either is refused anyway)."""
    deepest, values, stack = 0, 0, [(data, 0)]
    while stack and values <= MAX_VALUES:
        node, depth = stack.pop()
        values += 1
        if isinstance(node, Mapping | list):
            deepest = max(deepest, depth + 1)
            if depth + 1 <= MAX_NESTING:
                stack.extend((child, depth + 1) for child in (node.values() if isinstance(node, Mapping) else node))
    return deepest, values


class DuplicateKeyError(ValueError):
    """A key given twice in one mapping: YAML 1.2 and JSON's RFC 8259 call its meaning undefined, and a
    parser that keeps the last would silently drop the first."""


def unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """json.loads's object_pairs_hook: the object's keys, each once."""
    seen: dict[str, Any] = {}
    for key, value in pairs:
        if key in seen:
            raise DuplicateKeyError(f"key {key!r} given twice in one object")
        seen[key] = value
    return seen


#: YAML 1.2's core schema (what the format allows now), for the scalars PyYAML reads by YAML 1.1's:
#: there ``1_05.3`` is 105.3, ``no`` false, ``010`` eight, ``1:30`` ninety and ``1e-3`` text.
CORE_SCALARS = {
    "tag:yaml.org,2002:bool": (r"true|True|TRUE|false|False|FALSE", "tTfF"),
    "tag:yaml.org,2002:int": (r"[-+]?[0-9]+", "-+0123456789"),
    "tag:yaml.org,2002:float": ((r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
                                 r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)"), "-+0123456789."),
}


@functools.cache
def core_schema_loader() -> Any:
    """A yaml.SafeLoader that resolves booleans, integers and floats as YAML 1.2's core schema does (and
    no timestamps: a date stays text); everything else as SafeLoader."""
    import re

    import yaml

    class CoreSchemaLoader(yaml.SafeLoader):
        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            _unique_yaml_keys(node)
            return super().construct_mapping(node, deep=deep)

    replaced = {*CORE_SCALARS, "tag:yaml.org,2002:timestamp"}
    CoreSchemaLoader.yaml_implicit_resolvers = {
        first: [(tag, rx) for tag, rx in resolvers if tag not in replaced]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
    for tag, (pattern, first) in CORE_SCALARS.items():
        CoreSchemaLoader.add_implicit_resolver(tag, re.compile(f"^(?:{pattern})$"), list(first))
    CoreSchemaLoader.add_constructor("tag:yaml.org,2002:int",
                                     lambda loader, node: int(loader.construct_scalar(node), 10))
    return CoreSchemaLoader


def _unique_yaml_keys(node: Any) -> None:
    """A mapping node's keys, each once (a merge key's ``<<`` values may be overridden, as YAML allows)."""
    import yaml

    seen: set[str] = set()
    for key_node, _ in node.value:
        if isinstance(key_node, yaml.ScalarNode) and key_node.tag != "tag:yaml.org,2002:merge":
            if key_node.value in seen:
                line = key_node.start_mark.line + 1
                raise DuplicateKeyError(f"line {line}: key {key_node.value!r} given twice in one mapping")
            seen.add(key_node.value)


def load_config_document(
    path: str | os.PathLike[str], option: str = "--config", *, yaml_only: bool = False
) -> Mapping[str, Any]:
    """The whole --config document (YAML for .yaml/.yml or ``yaml_only``, else JSON) as a mapping, read
    with a size bound (a FIFO or /dev/zero is refused, not read forever): a summary.json's ``inputs`` are
    in it too. ``option`` names the file in messages."""
    path = Path(path)
    where = f"{option} {path}"
    try:
        text = read_regular_file(path, CONFIG_LIMIT).decode("utf-8-sig")  # JSON refuses a BOM
    except FileNotFoundError as e:
        raise ConfigError(f"{where}: no such configuration file") from e
    except (OSError, ValueError) as e:  # LimitError and UTF-8 errors are ValueErrors
        raise ConfigError(f"{where}: cannot read the configuration: {getattr(e, 'strerror', None) or e}") from e
    too_deep = f"{where}: the document is nested more than {MAX_NESTING} levels; a configuration has 4"
    if yaml_only or path.suffix.lower() in YAML_SUFFIXES:
        import yaml

        try:
            data = yaml.load(text, Loader=core_schema_loader())  # a SafeLoader, its scalars YAML 1.2's
        except DuplicateKeyError as e:
            raise ConfigError(f"{where}: {e}") from e
        except yaml.YAMLError as e:
            raise ConfigError(f"{where}: not valid YAML: {e}") from e
        except RecursionError as e:
            raise ConfigError(too_deep) from e
    else:
        try:
            data = json.loads(text, object_pairs_hook=unique_keys)
        except RecursionError as e:
            raise ConfigError(too_deep) from e
        except DuplicateKeyError as e:
            raise ConfigError(f"{where}: {e}") from e
        except ValueError as e:
            raise ConfigError(f"{where}: not valid JSON ({e}); YAML files need a .yaml or .yml name") from e
    depth, values = document_size(data)
    if depth > MAX_NESTING:
        raise ConfigError(too_deep)
    if values > MAX_VALUES:
        raise ConfigError(f"{where}: the document holds more than {MAX_VALUES:,} values (YAML aliases count "
                          f"each time they are used); a configuration holds a few hundred")
    if data is None:  # an empty file, comments only, or null: a truncated copy, not a wish for the defaults
        raise ConfigError(f"{where}: empty (no configuration keys); expected a YAML mapping or JSON object "
                          f"of them ({{}} for the defaults)")
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a JSON object (or YAML mapping), found {type(data).__name__}")
    return data


def read_config_file(path: str | os.PathLike[str], option: str = "--config") -> dict[str, Any]:
    """The configuration document of a YAML or JSON file, or of a summary.json's ``config``; ``option``
    names the file in messages."""
    config = load_config_document(path, option)
    if any(isinstance(v, Mapping) and "ros__parameters" in v for v in config.values()):  # "unknown key rgbd_mcl"
        raise ConfigError(f"{option} {path}: already a params file; give it to the node as it is "
                          f"(rgbd-mcl ros2 --params {path})")
    config = config.get("config", config)
    if not isinstance(config, Mapping):
        raise ConfigError(f'{option} {path}: "config" must be an object of configuration keys, found {config!r}')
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


def check_config(data: Mapping[str, Any], where: str = "config", cls: Any = None) -> None:
    """Raise ConfigError naming ``where.key`` for an unknown key or a value of the wrong kind: the whole
    document (``cls`` None: FilterConfig's fields and LOCALIZER_KEYS) or one section's dataclass."""
    fields = {f.name: f for f in dataclasses.fields(cls or FilterConfig)}
    defaults = (cls or FilterConfig)()
    known = sorted([*fields, *LOCALIZER_KEYS]) if cls is None else sorted(fields)
    for key, value in data.items():
        if cls is None and key == "recovery":
            if value is not None and not isinstance(value, Mapping):
                raise ConfigError(f"{where}.recovery: expected a mapping of RecoveryConfig fields or null, got "
                                  f"{value!r}")
            check_config(value or {}, f"{where}.recovery", RecoveryConfig)
            continue
        if cls is None and key in LOCALIZER_KEYS:
            continue  # LocalizerConfig checks its own
        if key not in fields:
            raise ConfigError(f"{where}.{shown(key)}: unknown key; expected one of {', '.join(known)}")
        if cls is None and key in SECTIONS:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{where}.{key}: expected a mapping of {SECTIONS[key].__name__} fields")
            check_config(value, f"{where}.{key}", SECTIONS[key])
            continue
        if value is None and "None" in str(fields[key].type):
            continue  # an optional field's null (recovery's regeneration_sigma and global_particles)
        expected = _expected(getattr(defaults, key), value)
        if expected is not None:
            raise ConfigError(f"{where}.{key}: expected {expected}, got {value!r}")


def localizer_config_from_file(path: str | os.PathLike[str], option: str = "--config") -> LocalizerConfig:
    """The LocalizerConfig of a configuration file or of a summary.json's ``config``."""
    return localizer_config_from_document(read_config_file(path, option), f"{path}: config")
