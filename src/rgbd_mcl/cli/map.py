"""``rgbd-mcl map build``: build a coloured point map and write it as PLY."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from rgbd_mcl.errors import ConfigError
from rgbd_mcl.map.point_map import ColorPointMap


def write_map_ply(path: str | Path, point_map: ColorPointMap) -> Path:
    """Write the map as binary PLY, through rgbd_mcl.map.io when it is installed, else with plyfile
    (x, y, z float32 and red, green, blue uint8)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        from rgbd_mcl.map.io import write_ply
    except ImportError:
        from plyfile import PlyData, PlyElement

        rows = np.empty(
            len(point_map), [(n, "f4") for n in "xyz"] + [(n, "u1") for n in ("red", "green", "blue")]
        )
        for i, n in enumerate("xyz"):
            rows[n] = point_map.xyz[:, i]
        for i, n in enumerate(("red", "green", "blue")):
            rows[n] = point_map.rgb[:, i]
        PlyData([PlyElement.describe(rows, "vertex")], text=False).write(str(out))
    else:
        write_ply(out, point_map)
    return out


def run_build(args: argparse.Namespace) -> int:
    if not args.sim:
        raise ConfigError("map build: expected --sim (the simulated apartment is the only source so far)")
    from rgbd_mcl.sim.mapping import MapConfig, apartment_map_cached

    start = time.perf_counter()
    cached = apartment_map_cached(
        MapConfig(voxel=args.voxel, seed=args.seed),
        args.cache_dir,
        not args.no_cache,
        progress=not args.quiet,
    )
    path = write_map_ply(args.output, cached.point_map)
    source = "cache" if cached.from_cache else "mapping route"
    print(
        f"map: {len(cached.point_map):,} points at {args.voxel} m from the {source} "
        f"in {time.perf_counter() - start:.1f} s -> {path}"
    )
    return 0


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("map", help="build and inspect coloured point maps")
    sub = parser.add_subparsers(dest="map_command", required=True)
    build = sub.add_parser("build", help="build a map and write it as PLY")
    build.add_argument(
        "--sim", action="store_true", help="map the simulated apartment along its mapping route"
    )
    build.add_argument("-o", "--output", required=True, type=Path, help="PLY file to write")
    build.add_argument("--voxel", type=float, default=0.02, help="voxel edge in metres (default 0.02)")
    build.add_argument("--seed", type=int, default=0, help="apartment and sensor-noise seed (default 0)")
    build.add_argument(
        "--cache-dir",
        type=Path,
        default=None,
        help="map cache folder (default $RGBD_MCL_CACHE or ~/.cache/rgbd-mcl)",
    )
    build.add_argument("--no-cache", action="store_true", help="rebuild without reading or writing the cache")
    build.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    build.set_defaults(run=run_build)
