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
