"""The layering holds, read two ways.

Statically, from the source: every import (lazy ones too) runs down or across the floors below, no two
packages import each other, and no package imports another's private module. ``python
tests/test_layering.py`` prints the graph: floors, arrows that run back up, circles.

Dynamically, in a fresh interpreter each (so what an earlier test imported cannot hide a leak): the
filter core loads nothing above it, and the command line's help loads no kernel.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from rgbd_mcl.cli import inputs, options

SRC = Path(__file__).resolve().parents[1] / "src" / "rgbd_mcl"
#: Bottom to top: a package (or top-level module) may import its own floor and those below it.
#: The package's own __init__ (the lazy public API) and the ``__main__`` entry points stand above all.
FLOORS: tuple[tuple[str, ...], ...] = (
    ("_types", "errors", "_validate", "_limits", "_files", "_cache", "_startup", "_spin", "geometry", "color", "camera",
     "trajectory", "evaluation", "rosmsg"),
    ("map",),
    ("mcl", "frames"),
    ("gpu", "parallel"),
    ("datasets",),
    ("sim",),
    ("pipeline", "recording", "studies", "viz"),
    ("ros2", "cli"),
)
FLOOR = {unit: level for level, units in enumerate(FLOORS) for unit in units}


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, name: str, modules: set[str]) -> Iterator[str]:
    """The project modules ``path`` imports, at any depth of its code."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name.startswith("rgbd_mcl."))
        elif isinstance(node, ast.ImportFrom):
            parts = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            base = ".".join(parts + (node.module.split(".") if node.module else []))
            for a in node.names:  # "from pkg import module" names the module itself
                target = f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                if target.startswith("rgbd_mcl."):
                    yield target


def import_edges() -> list[tuple[str, str]]:
    """(importer, imported) for every import between the project's own modules, entry points left out."""
    paths = {_module_name(p): p for p in SRC.rglob("*.py")}
    entries = {"rgbd_mcl"} | {m for m in paths if m.endswith("__main__")}
    return sorted({(m, t) for m, p in paths.items() if m not in entries for t in _imports(p, m, set(paths))
                   if t != m})


def unit(module: str) -> str:
    """The layering unit of a module: its top-level package or module under rgbd_mcl."""
    return module.split(".")[1]


def _circles(edges: list[tuple[str, str]]) -> list[list[str]]:
    """Strongly connected sets of two or more units (Tarjan)."""
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(unit(a), set()).add(unit(b))
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = [stack.pop()]
            while component[-1] != v:
                component.append(stack.pop())
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def back_arrows(edges: list[tuple[str, str]]) -> list[tuple[str, str]]:
    return [(a, b) for a, b in edges if FLOOR[unit(a)] < FLOOR[unit(b)]]


def private_reaches(edges: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """Imports of a private module (``_name`` below a package) from outside that package."""
    return [(a, b) for a, b in edges
            if unit(a) != unit(b) and any(part.startswith("_") for part in b.split(".")[2:])]


def report() -> str:
    edges = import_edges()
    lines = ["floors, bottom first:"]
    for level, units in enumerate(FLOORS):
        lines.append(f"  {level}: {', '.join(units)}")
    for title, found in (("arrows back up", back_arrows(edges)), ("private modules reached from outside",
                                                                  private_reaches(edges))):
        lines.append(f"{title}: {len(found)}")
        lines.extend(f"  {a} -> {b}" for a, b in found)
    circles = _circles(edges)
    lines.append(f"circles between packages: {len(circles)}")
    lines.extend(f"  {' <-> '.join(c)}" for c in circles)
    return "\n".join(lines)


def test_every_package_has_a_floor() -> None:
    units = {unit(m) for edge in import_edges() for m in edge}
    assert sorted(units - set(FLOOR)) == []


def test_no_import_runs_back_up_a_floor() -> None:
    assert back_arrows(import_edges()) == [], report()


def test_no_two_packages_import_each_other() -> None:
    assert _circles(import_edges()) == [], report()


def test_no_package_reaches_into_another_packages_private_modules() -> None:
    assert private_reaches(import_edges()) == [], report()


def test_the_graph_reader_sees_lazy_and_relative_imports(tmp_path: Path) -> None:
    """The reader itself: an import inside a function and one written relatively are arrows too."""
    source = tmp_path / "probe.py"
    source.write_text("def f():\n    from rgbd_mcl.cli import main\nfrom .. import geometry\n")
    found = set(_imports(source, "rgbd_mcl.map.probe", {"rgbd_mcl.geometry"}))
    assert found == {"rgbd_mcl.cli", "rgbd_mcl.geometry"}
    assert back_arrows([("rgbd_mcl.map.probe", "rgbd_mcl.cli")]) == [("rgbd_mcl.map.probe", "rgbd_mcl.cli")]
    assert _circles([("rgbd_mcl.gpu.a", "rgbd_mcl.parallel"), ("rgbd_mcl.parallel", "rgbd_mcl.gpu")]) == [
        ["gpu", "parallel"]]
    assert private_reaches([("rgbd_mcl.gpu.a", "rgbd_mcl.map._find")]) == [("rgbd_mcl.gpu.a", "rgbd_mcl.map._find")]


def _modules_after(code: str) -> set[str]:
    script = f"import json, sys\n{code}\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=120)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


#: What the filter core (rgbd_mcl.mcl) may never load: I/O, datasets, the simulator, plotting, the CLI,
#: the pipeline and studies above it, and the threaded strategies.
FORBIDDEN_FOR_CORE = ("rgbd_mcl.cli", "rgbd_mcl.viz", "rgbd_mcl.datasets", "rgbd_mcl.sim", "rgbd_mcl.pipeline",
                      "rgbd_mcl.studies", "rgbd_mcl.parallel", "matplotlib", "tqdm", "rosbags")


def test_the_filter_core_loads_no_io_simulator_plotting_or_cli() -> None:
    loaded = _modules_after("import rgbd_mcl.mcl.localizer, rgbd_mcl.mcl.filter, rgbd_mcl.mcl.recovery, "
                            "rgbd_mcl.mcl.deadline, rgbd_mcl.mcl.observation")
    assert "rgbd_mcl.mcl.localizer" in loaded
    leaked = sorted(m for m in loaded if m.startswith(FORBIDDEN_FOR_CORE))
    assert leaked == []


@pytest.mark.parametrize("argv", [["--help"], ["localize", "--help"], ["demo", "--help"], ["bench", "threads", "--help"]])
def test_help_loads_no_kernel(argv: list[str]) -> None:
    code = (f"from rgbd_mcl.cli import main\ntry:\n    main({argv!r})\nexcept SystemExit:\n    pass")
    loaded = _modules_after(code)
    assert "rgbd_mcl.cli" in loaded
    assert not {"numba", "scipy"} & {m.split(".")[0] for m in loaded}
    assert not [m for m in loaded if m.rsplit(".", 1)[-1].startswith("_") and "kernels" in m]


def test_the_public_api_is_curated_and_lazy() -> None:
    import rgbd_mcl

    assert {"Localizer", "read_map", "build_index", "FilterConfig", "Intrinsics"} <= set(rgbd_mcl.__all__)
    for name in rgbd_mcl.__all__:
        assert getattr(rgbd_mcl, name) is not None
    assert "numba" not in _modules_after("import rgbd_mcl")


def test_the_command_line_name_lists_match_the_registries() -> None:
    from rgbd_mcl.datasets import DATASET_KINDS
    from rgbd_mcl.map.index import INDEX_NAMES
    from rgbd_mcl.mcl.resampling import RESAMPLING_NAMES
    from rgbd_mcl.parallel import DEVICE_STRATEGY_NAMES, STRATEGY_NAMES

    assert options.INDEX_NAMES == INDEX_NAMES
    assert options.STRATEGY_NAMES == STRATEGY_NAMES
    assert options.DEVICE_STRATEGY_NAMES == DEVICE_STRATEGY_NAMES
    assert inputs.DATASET_KINDS == DATASET_KINDS
    assert options.RESAMPLING_NAMES == RESAMPLING_NAMES


if __name__ == "__main__":
    print(report())
