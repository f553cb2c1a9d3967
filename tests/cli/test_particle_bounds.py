"""--min-particles / --max-particles: adaptive counts for --global by default, fixed counts otherwise."""

import pytest

from rgbd_mcl.cli import build_parser
from rgbd_mcl.cli import demo as demo_cli
from rgbd_mcl.cli import localize as localize_cli
from rgbd_mcl.errors import ConfigError


def localize_config(*argv: str):
    return localize_cli.localizer_config(build_parser().parse_args(["localize", "seq", "--map", "m.ply", "--out", "o", *argv])).filter


def demo_config(*argv: str):
    args = build_parser().parse_args(["demo", *argv])
    args.particles = args.particles or 200  # as the demo fills it in
    return demo_cli.filter_config(args)


@pytest.mark.parametrize("config", [localize_config, demo_config])
def test_global_adapts_from_the_tracking_count_and_tracking_stays_fixed(config):
    assert config().adaptive is None  # a tracking run is the fixed-count filter it always was
    adaptive = config("--global").adaptive
    assert (adaptive.min_particles, adaptive.max_particles) == (200, 5000)
    adaptive = config("--global", "--particles", "300", "--max-particles", "2000").adaptive
    assert (adaptive.min_particles, adaptive.max_particles) == (300, 2000)
    tracking = config("--min-particles", "100")
    assert tracking.adaptive.min_particles == 100 and tracking.particles == 200
    with pytest.raises(ConfigError, match="--min-particles/--max-particles"):
        config("--min-particles", "600", "--max-particles", "500")


@pytest.mark.parametrize("config", [localize_config, demo_config])
def test_a_small_memory_budget_lowers_the_default_global_maximum(config, monkeypatch):
    """--memory-budget 2M holds 3,276 particles: --global's default maximum of 5,000 was refused as
    'options.adaptive.max_particles', a key the user never wrote; it now starts from what the budget holds."""
    from rgbd_mcl import _limits

    monkeypatch.setattr(_limits, "_budget", 2 << 20)
    assert config("--global").adaptive.max_particles == (2 << 20) // _limits.BYTES_PER_PARTICLE == 3276


def test_a_maximum_beyond_the_memory_budget_is_refused_by_its_option(tmp_path, capsys):
    """The budget is set once the command line is parsed, so --max-particles' own type checks it against
    the default budget; the bounds check it against the one given."""
    import numpy as np

    from rgbd_mcl.cli import main
    from rgbd_mcl.map.io import write_map
    from rgbd_mcl.map.point_map import ColorPointMap

    write_map(tmp_path / "m.ply", ColorPointMap.from_rgb(np.zeros((4, 3)), np.zeros((4, 3))))
    argv = ["--memory-budget", "2M", "localize", str(tmp_path), "--map", str(tmp_path / "m.ply"), "--out",
            str(tmp_path / "o"), "--global", "--max-particles", "5000"]
    assert main(argv) == 2
    assert capsys.readouterr().err.strip() == ("rgbd-mcl: error: --max-particles: expected at most 3,276 (the "
                                               "memory budget / 640 bytes), got 5,000")
