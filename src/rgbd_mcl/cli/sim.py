"""``rgbd-mcl sim export DIR``: the simulated apartment's route written as a user's ground robot would
record it (TUM layout, camera ground truth, base odometry, mount and intrinsics files, map as PLY)."""

from __future__ import annotations

import argparse
from typing import Any, cast

from rgbd_mcl._files import creating
from rgbd_mcl.cli import interrupts, validate
from rgbd_mcl.cli.inputs import UP_AXES
from rgbd_mcl.errors import ConfigError

ROUTE_NAMES = ("quick", "localization", "mapping")  # rgbd_mcl.sim.dataset.ROUTES
#: Peak bytes per point of `sim building` (the map and its file's buffer): 44 measured at 10 million
#: points (643 MB resident, 200 MB of it the process), with a margin.
BUILDING_BYTES_PER_POINT = 64


def run_export(args: argparse.Namespace) -> int:
    import sys

    from rgbd_mcl.sim.export import ExportOptions, export_recording

    options = ExportOptions(route=args.route, frames=args.frames, every=args.every, stride=args.stride,
                            seed=args.seed, height=args.camera_height, pitch_deg=args.camera_pitch, up=args.up,
                            odometry_noise=args.odometry_noise, slip=args.slip, write_map=not args.no_map,
                            voxel=args.voxel)
    try:
        done = export_recording(args.folder, options, args.cache_dir, progress=not args.quiet and sys.stderr.isatty())
    except BaseException as error:
        if interrupts.interrupted(error) and (args.folder / "rgb.txt").is_file():
            print(f"sim export: {args.folder} holds the frames written before the interrupt (a shorter recording"
                  f"{'' if args.no_map else ', without map.ply'})", file=sys.stderr)
        raise
    print(f"sim export: {done['frames']} frames of the {done['route']} route ({done['length_m']:.1f} m), camera "
          f"{args.camera_height} m up pitched {args.camera_pitch} deg down, world {args.up}-up -> {args.folder}: "
          f"{', '.join(done['files'])}; odometry ends {100 * cast(float, done['odometry_final_error_m']):.0f} cm off"
          + (" (wheel slip)" if args.slip else ""))
    extra = "" if args.up == "z" else f" --up {args.up}"
    if "calibration-planar.yaml" in done["files"]:  # the simulated robot's own model, not a real camera's
        extra += f" --config {args.folder}/calibration-planar.yaml"
    if not args.no_map and not args.quiet:
        print(f"next: rgbd-mcl localize {args.folder} --map {args.folder}/map.ply --odometry "
              f"{args.folder}/odometry.txt --base-to-camera {args.folder}/base_to_camera.txt{extra} --out results")
    return 0


def run_building(args: argparse.Namespace) -> int:
    import time

    from rgbd_mcl._limits import memory_budget
    from rgbd_mcl.cli.map import check_map_output
    from rgbd_mcl.map.io import write_map
    from rgbd_mcl.sim.building import building_map
    from rgbd_mcl.sim.mapping import MapConfig, apartment_map_cached

    start = time.perf_counter()
    check_map_output(args.output)
    unit = apartment_map_cached(MapConfig(voxel=args.voxel, seed=args.seed), args.cache_dir).point_map
    points = len(unit) * args.floors * args.units
    if points * BUILDING_BYTES_PER_POINT > memory_budget():  # before, it built whatever the budget said
        raise ConfigError(f"--floors {args.floors} --units {args.units}: {points:,} points, about "
                          f"{points * BUILDING_BYTES_PER_POINT:,} bytes to build and write; more than the memory "
                          f"budget of {memory_budget():,} bytes (--memory-budget)")
    point_map = building_map(unit, args.floors, args.units)
    with creating(args.output) as tmp:
        write_map(tmp, point_map)
    print(f"sim building: {args.floors} storeys x {args.units} apartments, {len(point_map):,} points "
          f"in {time.perf_counter() - start:.1f} s -> {args.output}")
    return 0


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("sim", help="the simulated apartment as a user's recording, or a building of it")
    sub = parser.add_subparsers(dest="sim_command", required=True)
    p = sub.add_parser("export", help="write a route as a ground robot records it (TUM layout, PLY map)",
                       description="Writes DIR/rgb/, depth/ (16-bit PNG, 5000 per metre), rgb.txt, depth.txt, "
                                   "groundtruth.txt (T_world_camera), odometry.txt (T_odom_base, wheel "
                                   "odometry), base_to_camera.txt (x y z qx qy qz qw), intrinsics.txt "
                                   "(fx fy cx cy width height) and map.ply.")
    p.add_argument("folder", type=validate.path_arg, help="new (or empty) folder to write")
    p.add_argument("--route", choices=ROUTE_NAMES, default="quick",
                   help="quick (about 4 m), localization (about 20 m) or mapping (default quick)")
    p.add_argument("--frames", type=validate.whole(2, 10**6), default=None,
                   help="export only the first N frames (default all)")
    p.add_argument("--every", type=validate.whole(1, 1000), default=1,
                   help="keep every n-th route pose, 10 Hz / n (default 1)")
    p.add_argument("--stride", type=validate.whole(1, 64), default=1,
                   help="render every n-th pixel: 640x480 / n images (default 1; 4 gives 160x120)")
    p.add_argument("--seed", type=validate.SEED, default=0,
                   help="apartment, sensor-noise and odometry seed (default 0)")
    p.add_argument("--camera-height", type=validate.number(0.0, 2.4, open_low=True), default=0.6,
                   help="camera height above the floor, m, below the apartment's 2.5 m ceiling (default 0.6)")
    p.add_argument("--camera-pitch", type=validate.number(-90.0, 90.0), default=10.0,
                   help="camera pitch below horizontal, deg, -90 to 90 (default 10)")
    p.add_argument("--up", choices=UP_AXES, default="z", help="the exported world's up axis (default z)")
    p.add_argument("--odometry-noise", type=validate.number(0.0, 10.0), default=1.0,
                   help="factor on the default wheel-odometry noise, 0 to 10 (default 1; 0: exact)")
    p.add_argument("--slip", action="store_true",
                   help="wheel slip: the encoders over-read in bursts on fast turns and while crossing a doorway "
                        "threshold (rgbd_mcl.datasets.odometry.WheelSlip)")
    p.add_argument("--no-map", action="store_true", help="do not write map.ply (build one with `map build`)")
    p.add_argument("--voxel", type=validate.SIM_VOXEL, default=0.02, help="map voxel edge, m (default 0.02)")
    p.add_argument("--cache-dir", type=validate.path_arg, default=None,
                   help="map cache folder (default $RGBD_MCL_CACHE or ~/.cache/rgbd-mcl)")
    p.add_argument("-q", "--quiet", action="store_true", help="print the summary line only")
    p.set_defaults(run=run_export)

    b = sub.add_parser("building", help="a block of flats: the apartment's map repeated over storeys (large maps)",
                       description="The apartment's map repeated side by side along x and storey above storey, "
                                   "the unit at the origin where the apartment is: `sim export` recordings "
                                   "localize in it unchanged. 5 storeys x 4 units at 2 cm: about 10 million points.")
    b.add_argument("-o", "--output", required=True, type=validate.new_file_arg, help="map file to write (.ply, .pcd, .npz, .las, .laz)")
    b.add_argument("--floors", type=validate.whole(1, 100), default=5, help="storeys (default 5)")
    b.add_argument("--units", type=validate.whole(1, 100), default=4, help="apartments per storey (default 4)")
    b.add_argument("--voxel", type=validate.SIM_VOXEL, default=0.02, help="apartment map voxel edge, m (default 0.02)")
    b.add_argument("--seed", type=validate.SEED, default=0, help="apartment seed (default 0)")
    b.add_argument("--cache-dir", type=validate.path_arg, default=None,
                   help="apartment map cache folder (default $RGBD_MCL_CACHE or ~/.cache/rgbd-mcl)")
    b.set_defaults(run=run_building)
