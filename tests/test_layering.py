"""The layering holds: the filter core loads nothing above it, and the command line's help loads no
kernel. Each check runs in a fresh interpreter, so what an earlier test imported cannot hide a leak."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from rgbd_mcl.cli import options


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
    assert options.DATASET_KINDS == DATASET_KINDS
    assert options.RESAMPLING_NAMES == RESAMPLING_NAMES
