"""``rgbd-mcl demo``: the built-in end-to-end run on the simulated apartment.

Builds (or loads from the cache) the apartment and its map, then localizes the robot along the 20 m
route from the hallway through the dining room to the bedroom (``--kidnap``: carried from the dining room
straight to the bedroom, and found again by augmented MCL). Everything lands in
results/<timestamp>/ (``latest`` links to the newest): the map (PLY), TUM trajectories written as the
run goes, per-iteration records, summary.json and plots.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from rgbd_mcl.cli import outputs, validate
from rgbd_mcl.cli.options import (
    RESAMPLING_NAMES,
    add_execution_arguments,
    add_particle_bounds_arguments,
    check_device,
    particle_bounds,
)
from rgbd_mcl.errors import ConfigError

#: Particles of a recovery's re-initialisation (--global adapts its count: cli.options.MAX_PARTICLES).
GLOBAL_PARTICLES = 5000
#: --kidnap without an iteration carries the robot off this far along the route.
KIDNAP_SHARE = 0.4


#: Regeneration noise for global localization (metres, metres, radians): wider than tracking's, so the
#: copies of the best quarter explore the basin around a rough first fit instead of sharpening it.
GLOBAL_REGENERATION_SIGMA = (0.04, 0.04, 0.02)


def robot_model(args: argparse.Namespace) -> Path | None:
    """The simulated robot's calibration (rgbd_mcl.sim.calibrations), or None: the filter's generic
    defaults, with --generic-model and for a recovery. calibrate's search check chose the file's colour
    noise so that every global start on its recording found the robot (10 of 10 on the demo's route), but
    it does not cover a recovery's re-initialisation: under the file 8 of 10 kidnapped robots are found
    within 50 iterations, under the defaults 10 of 10 (README, "The simulated robot's own calibration")."""
    from rgbd_mcl.sim.calibrations import calibration_file

    if args.generic_model or recovery_on(args):
        return None
    return calibration_file("planar")


def filter_config(args: argparse.Namespace) -> Any:
    """The FilterConfig the options ask for, on ``robot_model``'s file or the filter's defaults."""
    from rgbd_mcl.pipeline.config import read_config_file

    model = robot_model(args)
    return filter_config_on({} if model is None else read_config_file(model, "the simulated robot's calibration"), args)


def filter_config_on(data: dict[str, Any], args: argparse.Namespace) -> Any:
    """The FilterConfig of a configuration document ``data`` with the demo's options over it."""
    from rgbd_mcl.mcl.filter import filter_config_from_dict

    data = dict(data)
    data.update(particles=args.particles, points=args.points, seed=args.seed)
    data["sensor"] = {**data.get("sensor", {}), "use_color": not args.no_color, "weighting": args.weighting}
    if args.global_start:
        data["regeneration_sigma"] = GLOBAL_REGENERATION_SIGMA
    if args.resampling is not None:
        data["resampling"] = args.resampling
    bounds = particle_bounds(args, args.particles)
    if bounds is not None:
        data["adaptive"] = bounds
    return filter_config_from_dict(data)


def run_demo(args: argparse.Namespace) -> int:
    from rgbd_mcl.pipeline.results import new_run_folder, running_status, write_json

    start = time.perf_counter()
    outputs.check_outputs(args)
    check_device(args.strategy, args.index)
    from rgbd_mcl.sim.kidnap import KIDNAP_NAMES

    if args.kidnap_to is not None and args.kidnap is None:  # these were dropped without a word
        raise ConfigError("--kidnap-to: where --kidnap puts the robot down; give --kidnap too")
    if args.recovery_particles is not None and not recovery_on(args):
        raise ConfigError("--recovery-particles: the particles of a recovery; give --recovery or --kidnap too")
    args.kidnap_to = args.kidnap_to or "bedroom"
    args.recovery_particles = args.recovery_particles or GLOBAL_PARTICLES
    if args.kidnap_to not in KIDNAP_NAMES:
        raise ConfigError(f"--kidnap-to: expected one of {', '.join(KIDNAP_NAMES)}, got {args.kidnap_to!r}")
    run_dir = new_run_folder(args.out, latest=False)  # `latest` moves once the run has finished
    # Written first and rewritten as the run goes, so even a run stopped while the map loads says so.
    summary: dict[str, Any] = {**running_status("starting"), "command": "demo", "iterations": 0}
    write_json(run_dir / "summary.json", summary)
    seen: list[Any] = []
    # Ctrl-C, SIGTERM or an error: the trajectory files are complete up to there, and the summary
    # says what ran.
    with outputs.run_status(run_dir, summary, seen):
        print(f"demo: results in {run_dir}")
        return _demo(args, run_dir, summary, seen, start)


def recovery_on(args: argparse.Namespace) -> bool:
    """--recovery or --no-recovery as given, else on with --kidnap."""
    return args.kidnap is not None if args.recovery is None else bool(args.recovery)


def _demo(
    args: argparse.Namespace, run_dir: Path, summary: dict[str, Any], seen: list[Any], start: float
) -> int:
    import sys

    from tqdm import tqdm

    from rgbd_mcl._cache import announce_compilation
    from rgbd_mcl.datasets.base import Step
    from rgbd_mcl.map.io import write_ply
    from rgbd_mcl.mcl.recovery import RecoveryConfig
    from rgbd_mcl.pipeline.config import LocalizerConfig, to_document
    from rgbd_mcl.pipeline.results import RunWriter, running_status, write_json
    from rgbd_mcl.pipeline.run import Record
    from rgbd_mcl.pipeline.simulated import RunOptions, episode_world, localize_route
    from rgbd_mcl.sim.world import prepare_world
    from rgbd_mcl.viz import plot_topdown

    bars = not args.quiet and sys.stderr.isatty()  # progress bars only for a person watching
    world = prepare_world(seed=args.seed, quick=args.quick, voxel=args.voxel, cache_dir=args.cache_dir,
                          use_cache=not args.no_cache, progress=bars)
    how = "loaded from cache" if world.map_from_cache else "built"
    print(f"map: {len(world.point_map):,} points {how} in {world.map_seconds:.1f} s")
    model = robot_model(args)
    print("model: the filter's defaults, fitted to a real camera" if model is None else
          "model: the simulated robot's calibration (--generic-model: the filter's defaults)")
    write_ply(run_dir / "map.ply", world.point_map)
    rooms = [(r.name, r.center) for r in world.scene.rooms]
    plot_topdown(world.point_map, {f"mapping ({world.mapping.length:.0f} m)": world.mapping.poses,
                                   f"{world.localization.name} ({world.localization.length:.0f} m)":
                                   world.localization.poses},
                 run_dir / "map_topdown.png", rooms=rooms,
                 title=f"simulated apartment, seed {world.seed}: {len(world.point_map):,} map points")

    if args.particles is None:
        args.particles = 200
    kidnap_at = None
    if args.kidnap is not None:
        kidnap_at = args.kidnap if args.kidnap >= 0 else int(KIDNAP_SHARE * len(world.localization))
        if not 1 <= kidnap_at < len(world.localization):
            raise ConfigError(f"--kidnap {kidnap_at}: expected an iteration in 1..{len(world.localization) - 1}, "
                              "within the route")
    use_recovery = recovery_on(args)
    recovery = None
    if use_recovery:
        recovery = RecoveryConfig(global_particles=max(args.particles, args.recovery_particles))
    config = LocalizerConfig(filter=filter_config(args), index=args.index, strategy=args.strategy,
                             threads=args.threads, recovery=recovery)
    options = RunOptions(config=config, global_start=args.global_start, iterations=args.iterations,
                         kidnap_at=kidnap_at, kidnap_to=args.kidnap_to)
    episode = episode_world(world, options)  # what localize_route will run: the route, kidnapped or not
    total = min(len(episode.localization), args.iterations or len(episode.localization))
    run_options = {k: v for k, v in vars(options).items() if k != "config"}
    summary.update(running_status(), inputs={"source": f"sim:{world.localization.name}", "map": "map.ply",
                                             "model": "generic" if model is None else "simulated robot"},
                   config=to_document(config), world=world.config(), options=run_options)
    write_json(run_dir / "summary.json", summary)
    announce_compilation("demo")
    bar = tqdm(total=total, desc="localizing", unit="it", dynamic_ncols=True, disable=not bars)
    with RunWriter(run_dir, world.camera.T_base_camera) as writer, \
            outputs.run_observers(args, run_dir, "rgbd-mcl demo") as observers:

        def show(record: Record, step: Step) -> None:
            outputs.keep(writer, seen, record, step)
            bar.set_postfix_str(f"{1000 / max(sum(record.timings_ms.values()), 1e-6):5.1f} Hz  "
                                f"error {100 * record.position_error_m:5.1f} cm")
            bar.update()

        try:
            _, result = localize_route(world, options, show, observers)
        finally:
            bar.close()
    outputs.mark_done(run_dir, summary, result, args.json)
    outputs.write_plots(args, run_dir, world.point_map)
    print(f"ATE RMSE {100 * summary['ate_rmse_m']:.1f} cm (max {100 * summary['ate_max_m']:.1f} cm), "
          f"yaw RMSE {summary['yaw_rmse_deg']:.2f} deg; odometry alone {100 * summary['odometry_ate_rmse_m']:.1f} cm; "
          f"{summary['iteration_ms_median']:.1f} ms per iteration (median), {summary['hz']:.0f} Hz")
    if "particle_counts" in summary:
        counts = summary["particle_counts"]
        print(f"particles (KLD sampling): up to {counts['max']}, {counts['final']} at the end")
    if kidnap_at is not None:
        after = summary["kidnap"]["recovered_after_iterations"]
        found = "not found again" if after is None else (
            f"found again (error < 20 cm for good) after {after} iterations")
        print(f"kidnapped to the {args.kidnap_to} at iteration {kidnap_at}: {found}")
    if recovery is not None:
        rec = summary["recovery"]
        print(f"recovery: {rec['reinitialisations']} re-initialisations (up to {rec['max_particles']} "
              f"particles), {rec['injections']} injections")
    print(f"wrote {', '.join(sorted(p.name for p in run_dir.iterdir()))} in {time.perf_counter() - start:.1f} s")
    return 0


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("demo", help="end-to-end run on the built-in simulated apartment")
    parser.add_argument("--out", type=validate.path_arg, default=Path("results"), help="results root folder (default results)")
    parser.add_argument("--seed", type=validate.SEED, default=0, help="apartment, noise, odometry and filter seed")
    parser.add_argument("--quick", action="store_true", help="a short route and a coarser map (smoke test)")
    parser.add_argument("--global", dest="global_start", action="store_true",
                        help="global localization: particles uniform over the free floor")
    parser.add_argument("--particles", type=validate.PARTICLES, default=None,
                        help="particles when tracking (default 200); --global adapts the count, see below")
    add_particle_bounds_arguments(parser)
    parser.add_argument("--points", type=validate.SIM_POINTS, default=300, help="points of each frame per iteration (|Z'|)")
    add_execution_arguments(parser)
    parser.add_argument("--resampling", choices=RESAMPLING_NAMES, default=None,
                        help="resampling scheme (default systematic; paper: the paper's keep-the-best-half)")
    parser.add_argument("--weighting", choices=("product", "sum"), default="product")
    parser.add_argument("--no-color", action="store_true", help="geometry-only likelihood")
    parser.add_argument("--generic-model", action="store_true",
                        help="the filter's defaults (fitted to a real camera, several times wider than the "
                             "simulator's errors) instead of the simulated robot's calibration")
    parser.add_argument("--iterations", type=validate.ITERATIONS, default=None, help="stop after this many iterations")
    parser.add_argument("--kidnap", type=validate.whole(0), nargs="?", const=-1, default=None, metavar="ITERATION",
                        help=f"carry the robot off at this iteration (default {KIDNAP_SHARE:.0%}% along the "
                             "route); odometry does not notice. Turns on --recovery")
    # no choices=: they live in rgbd_mcl.sim.kidnap, whose import would slow every command down
    parser.add_argument("--kidnap-to", default=None, metavar="PLACE",
                        help="where it is put down: bedroom (default), kitchen or living-room")
    parser.add_argument("--recovery", action=argparse.BooleanOptionalAction, default=None,
                        help="augmented MCL: re-initialise when the likelihood collapses "
                             "(default: with --kidnap)")
    parser.add_argument("--recovery-particles", type=validate.PARTICLES, default=None,
                        help=f"particles of a recovery's re-initialisation (default {GLOBAL_PARTICLES}), "
                             "shrunk back once the robot is found")
    parser.add_argument("--json", type=validate.new_file_arg, default=None, help="also write the summary here")
    outputs.add_output_arguments(parser)
    parser.add_argument("--voxel", type=validate.SIM_VOXEL, default=0.02, help="map voxel edge in metres (default 0.02)")
    parser.add_argument("--cache-dir", type=validate.path_arg, default=None,
                        help="map cache folder (default $RGBD_MCL_CACHE or ~/.cache/rgbd-mcl)")
    parser.add_argument("--no-cache", action="store_true", help="rebuild the map without the cache")
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="no progress bars (none either when stderr is not a terminal)")
    parser.set_defaults(run=run_demo)
