"""``rgbd-mcl demo``: the built-in end-to-end run on the simulated apartment.

Stage 1 (this module so far): build the apartment, map it along the mapping route, and write the map
(PLY), a top-down picture with both routes and the configuration into results/<timestamp>/, with a
``latest`` link to the newest run.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from datetime import datetime
from pathlib import Path
from typing import Any

from rgbd_mcl.cli.map import write_map_ply


def make_run_dir(root: Path) -> Path:
    """A fresh results/<timestamp>/ folder, and results/latest pointing at it."""
    root.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    run = root / stamp
    n = 1
    while run.exists():
        n += 1
        run = root / f"{stamp}-{n}"
    run.mkdir()
    latest = root / "latest"
    tmp = root / f".latest-{os.getpid()}"
    try:
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(run.name, target_is_directory=True)
        os.replace(tmp, latest)  # atomic, so a reader never finds "latest" missing
    except OSError:
        tmp.unlink(missing_ok=True)  # no symlinks here (some file systems): the run itself is what matters
    return run


def run_demo(args: argparse.Namespace) -> int:
    from rgbd_mcl.sim.pipeline import prepare_world
    from rgbd_mcl.viz import plot_topdown

    start = time.perf_counter()
    run = make_run_dir(args.out)
    print(f"demo: results in {run}")
    world = prepare_world(
        seed=args.seed,
        quick=args.quick,
        voxel=args.voxel,
        cache_dir=args.cache_dir,
        use_cache=not args.no_cache,
        progress=True,
    )
    how = "loaded from cache" if world.map_from_cache else "built"
    print(f"map: {len(world.point_map):,} points {how} in {world.map_seconds:.1f} s")
    write_map_ply(run / "map.ply", world.point_map)
    routes = {
        f"mapping ({world.mapping.length:.0f} m)": world.mapping.poses,
        f"{world.localization.name} ({world.localization.length:.0f} m)": world.localization.poses,
    }
    plot_topdown(
        world.point_map,
        routes,
        run / "map_topdown.png",
        rooms=[(r.name, r.center) for r in world.scene.rooms],
        title=f"simulated apartment, seed {world.seed}: {len(world.point_map):,} map points",
    )
    args_used = {k: v for k, v in vars(args).items() if k != "run"}
    config: dict[str, Any] = {"command": "demo", "args": args_used, **world.config()}
    (run / "config.json").write_text(json.dumps(config, indent=2, default=str) + "\n")
    print(f"wrote map.ply, map_topdown.png, config.json in {time.perf_counter() - start:.1f} s")
    return 0


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("demo", help="end-to-end run on the built-in simulated apartment")
    parser.add_argument(
        "--out", type=Path, default=Path("results"), help="results root folder (default results)"
    )
    parser.add_argument("--seed", type=int, default=0, help="apartment, noise and odometry seed (default 0)")
    parser.add_argument("--quick", action="store_true", help="short route and a coarser mapping pass")
    parser.add_argument("--voxel", type=float, default=0.02, help="map voxel edge in metres (default 0.02)")
    parser.add_argument(
        "--cache-dir",
        type=Path,
        default=None,
        help="map cache folder (default $RGBD_MCL_CACHE or ~/.cache/rgbd-mcl)",
    )
    parser.add_argument("--no-cache", action="store_true", help="rebuild the map without the cache")
    parser.set_defaults(run=run_demo)
