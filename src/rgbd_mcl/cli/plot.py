"""``rgbd-mcl plot RUN_DIR``: the figures of a finished (or interrupted) run, from its folder alone."""

from __future__ import annotations

import argparse
from typing import Any

from rgbd_mcl.cli import validate


def run_plot(args: argparse.Namespace) -> int:
    from rgbd_mcl.viz.run_plots import plot_run

    validate.output_dir(args.out, "--out")
    point_map = None
    if args.map is not None:
        from rgbd_mcl.map.disk_cache import read_map_cached

        point_map = read_map_cached(args.map, allow_no_color=True, drop_non_finite=True)
    for path in plot_run(args.run_dir, point_map, args.out):
        print(f"wrote {path}")
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("plot", help="plot a run folder: top-down map with particles, errors and filter state")
    p.add_argument("run_dir", type=validate.path_arg, help="a run folder (demo or localize; OUT/latest works)")
    p.add_argument("--map", type=validate.path_arg, default=None,
                   help="map to draw under the run (default: the run's map.ply or the map its summary names)")
    p.add_argument("--out", type=validate.path_arg, default=None, help="folder for the PNGs (default the run folder)")
    p.set_defaults(run=run_plot)
