"""``rgbd-mcl bench threads`` and ``rgbd-mcl bench realtime``: the paper's thread-scaling experiment
(sec. V, Fig. 8) and the real-time mode, on the simulated apartment.

Thin shells over rgbd_mcl.studies.scaling.thread_scaling and rgbd_mcl.studies.realtime.realtime_study: this module
builds the world, prints the table as cells finish and rewrites the JSON after each one (atomically), so
an interrupted run keeps every figure it measured.
"""

from __future__ import annotations

import argparse
import math
import os
import threading
import time
from collections.abc import Callable
from datetime import datetime
from itertools import islice
from pathlib import Path
from typing import Any, TypeVar

from rgbd_mcl._limits import cores, max_particles, max_threads
from rgbd_mcl._validate import decimal, whole_number
from rgbd_mcl.cli import validate
from rgbd_mcl.cli.options import INDEX_NAMES, STRATEGY_NAMES
from rgbd_mcl.errors import ConfigError

DEFAULT_ROOT = Path("results")
T = TypeVar("T")


# ------------------------------------------------------------------------------------------- arguments


def comma_values(text: str, parse: Callable[[str], T], what: str) -> list[T]:
    """"a, b,c" parsed item by item ("3," is the list of 3 alone); an empty item ("1,,2", ",2") or a
    value given twice ("2,02") is refused, not dropped or run twice."""
    items = [v.strip() for v in text.strip().removesuffix(",").split(",")]
    try:
        values = [parse(v) for v in items if v]
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from error
    if not all(items) or len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"expected {what}, each once and none empty, got {text!r}")
    return values


def int_list(text: str, low: int = 1, high: int | None = None) -> list[int]:
    """"200,1000,10000" -> [200, 1000, 10000]."""
    values = comma_values(text, whole_number, "comma-separated whole numbers")
    if not values or min(values) < low or (high is not None and max(values) > high):
        span = f"in [{low}, {high:,}]" if high is not None else f">= {low}"
        raise argparse.ArgumentTypeError(f"expected whole numbers {span}, got {text!r}")
    return values


def particle_list(text: str) -> list[int]:
    return int_list(text, 4, max_particles())


#: What --plot may be: matplotlib's common formats, checked before the run (not after it).
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".tif", ".tiff", ".webp", ".eps", ".ps")


def rate_list(text: str) -> list[float]:
    """"30,100" -> [30.0, 100.0], each a rate in (0, MAX_RATE_HZ] Hz."""
    values = comma_values(text, decimal, "comma-separated numbers")
    if not values or not all(0 < v <= validate.MAX_RATE_HZ and math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected rates > 0 and <= {validate.MAX_RATE_HZ:g} Hz, got {text!r}")
    return values


def strategy_list(text: str) -> list[str]:
    """"serial,pool" -> ["serial", "pool"]: known strategies, at least one."""
    values = comma_values(text, str, f"a comma list of {', '.join(STRATEGY_NAMES)}")
    unknown = [v for v in values if v not in STRATEGY_NAMES]
    if not values or unknown:
        raise argparse.ArgumentTypeError(f"expected a comma list of {', '.join(STRATEGY_NAMES)}, got {text!r}")
    return values


def thread_list(text: str) -> list[int]:
    """A list ("1,2,4,8") or a maximum ("8" -> 1..8)."""
    values = int_list(text, 1, max_threads())
    return list(range(1, values[0] + 1)) if len(values) == 1 and "," not in text else values


def run_folder(args: argparse.Namespace, root: Path = DEFAULT_ROOT) -> Path:
    """``--out`` or a fresh results/bench-<timestamp>/, after checking every output path can be written."""
    from rgbd_mcl.pipeline.results import unique_folder

    plot = getattr(args, "plot", None)
    validate.distinct_outputs(("--json", args.json), ("--plot", plot))
    validate.output_dir(args.out or root, "--out")
    validate.output_file(args.json, "--json")
    validate.output_file(plot, "--plot")
    if plot is not None and plot.suffix.lower() not in PLOT_SUFFIXES:
        raise ConfigError(f"--plot {plot}: expected a figure file ending in {', '.join(PLOT_SUFFIXES)}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        return Path(args.out)
    return unique_folder(root, "bench-" + datetime.now().strftime("%Y%m%d-%H%M%S"))


def _world(args: argparse.Namespace, points: int, frames: int) -> tuple[Any, Any, list[Any], float]:
    """World, index, the first ``frames`` steps pre-rendered (not timed) and the index build time."""
    from rgbd_mcl.map.index import build_index
    from rgbd_mcl.mcl.filter import FilterConfig
    from rgbd_mcl.sim.episode import simulated_steps
    from rgbd_mcl.sim.world import prepare_world

    world = prepare_world(seed=args.seed, cache_dir=args.cache_dir)
    t0 = time.perf_counter()
    index = build_index(args.index, world.point_map, FilterConfig().sensor.radius)
    build_s = time.perf_counter() - t0
    route = world.localization
    steps = list(islice(simulated_steps(world.camera, route, world.odometry, points, args.seed),
                        max(1, min(frames, len(route)))))
    return world, index, steps, build_s


def _machine_line() -> str:
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    try:
        import numba

        layer = str(getattr(numba.config, "THREADING_LAYER", "n/a"))
    except ImportError:
        layer = "n/a"
    return f"machine: {cores()} cores, load average {load}, numba threading layer {layer}"


def _numba_layer() -> str | None:
    """The layer numba's parallel loops actually run on, once one has run (None before)."""
    try:
        import numba

        return str(numba.threading_layer())  # type: ignore[attr-defined]
    except (ImportError, ValueError):
        return None


def _fmt(value: Any, spec: str, width: int) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-".rjust(width)
    return format(value, spec).rjust(width)


# ---------------------------------------------------------------------------------------- bench threads

_THREADS_HEADER = (f"{'strategy':<14}{'T':>3}{'N':>7} {'mean':>8}{'median':>8}{'p95':>8} |{'pred':>6}{'corr':>8}"
                   f"{'resm':>6} |{'kern':>8}{'py-ovh':>7}{'disp':>6} |{'ns/pair':>8}{'cpu-ns':>7} |"
                   f"{'speedup':>8}{'vs-scipy':>9} |{'thr/s':>6}{'ctx/it':>7}{'load':>5}{'oth%':>5}")


def threads_row(r: dict[str, Any]) -> str:
    """One table row (times in ms per iteration)."""
    ph = r.get("phase_median_ms") or {}
    ctx = r.get("ctx_switches_per_iter") or {}
    row = (f"{r['strategy']:<14}{r['threads']:>3}{r['particles']:>7} {_fmt(r.get('mean_ms'), '.2f', 8)}"
           f"{_fmt(r.get('median_ms'), '.2f', 8)}{_fmt(r.get('p95_ms'), '.2f', 8)} |{_fmt(ph.get('predict'), '.2f', 6)}"
           f"{_fmt(ph.get('correct'), '.2f', 8)}{_fmt(ph.get('resample'), '.2f', 6)} |"
           f"{_fmt(r.get('kernel_ms'), '.2f', 8)}{_fmt(r.get('overhead_ms'), '.2f', 7)}"
           f"{_fmt(r.get('dispatch_ms'), '.2f', 6)} |{_fmt(r.get('correct_ns_per_pair'), '.1f', 8)}"
           f"{_fmt(r.get('correct_cpu_ns_per_pair'), '.0f', 7)} |{_fmt(r.get('speedup'), '.2f', 8)}"
           f"{_fmt(r.get('vs_baseline'), '.2f', 9)} |{_fmt(r.get('threads_started_per_s'), '.0f', 6)}"
           f"{_fmt(sum(ctx.values()) if ctx else None, '.1f', 7)}{_fmt(r.get('loadavg_1m'), '.1f', 5)}"
           f"{_fmt(None if r.get('others_cpu_share') is None else 100 * r['others_cpu_share'], '.0f', 5)}")
    if "ceiling" in r:
        row += (f" | ceiling {r['ceiling']:.2f}x: one process {r['alone_ms']:.2f} ms per call, two at once "
                f"{r['together_ms']:.2f} ms")
    if "ceiling_fraction" in r:
        row += f" | {100 * r['ceiling_fraction']:.0f} % of the two-process ceiling"
    if "rate_hz" in r:
        row += f" | {r['points_mean']:.0f} pts, {r['deadline_misses']} misses at {r['rate_hz']:g} Hz"
    return row


def hygiene_lines(records: list[dict[str, Any]], py_threads: tuple[int, int],
                  os_threads: tuple[int | None, int | None]) -> list[str]:
    """Thread-count check and the create-join thread churn, as printable lines."""
    from rgbd_mcl.studies.system import pid_max

    lines = [f"threads: python {py_threads[0]} before the run, {py_threads[1]} after"
             + (" (back to baseline)" if py_threads[0] == py_threads[1] else " (LEAKED)")
             + f"; OS {os_threads[0]} -> {os_threads[1]} (numba's prange pool, once started, stays)"]
    leaks = [r for r in records if r.get("py_threads_leaked")]
    if leaks:
        lines.append("leaked python threads in: " + ", ".join(f"{r['strategy']} T={r['threads']}" for r in leaks))
    cj = [r for r in records if r["strategy"] == "create-join"]
    if cj:
        top = max(cj, key=lambda r: r["threads_started_per_s"])
        limit = pid_max()
        wrap = f"; pid_max {limit}: the PID space turns over every {limit / top['threads_started_per_s']:.0f} s" \
            if limit and top["threads_started_per_s"] > 0 else ""
        lines.append(f"create-join: up to {top['threads_started_per_s']:.0f} threads created per second "
                     f"(T={top['threads']}, N={top['particles']}; {top['thread_ids']} distinct thread ids in "
                     f"{top['iterations']} iterations){wrap}")
    return lines


def write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    """The rows so far, rewritten after each one (an interrupted benchmark keeps what it measured); the
    first write makes the file, and leaves one that appeared at its name since the start as it is."""
    from rgbd_mcl._files import creating
    from rgbd_mcl.pipeline.results import write_json

    if len(rows) > 1:
        write_json(path, rows)
        return
    with creating(path) as tmp:
        write_json(tmp, rows)


def run_threads(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from rgbd_mcl.mcl.filter import FilterConfig
    from rgbd_mcl.pipeline.results import write_json
    from rgbd_mcl.studies.ceiling import TWO_PROCESS
    from rgbd_mcl.studies.scaling import plan_cells, thread_scaling
    from rgbd_mcl.studies.system import os_thread_count

    threads = args.threads or list(range(1, 2 * cores() + 1))
    strategies = args.strategies or list(STRATEGY_NAMES)
    cells = plan_cells(strategies, threads, args.particles, args.baseline_iterations > 0)
    out = run_folder(args)
    json_path, plot_path = args.json or out / "threads.json", args.plot or out / "threads.png"
    py0, os0 = threading.active_count(), os_thread_count()
    frames = max(args.warmup + args.iterations, args.baseline_iterations + 2)
    world, index, steps, build_s = _world(args, args.points, frames)
    # the paper's experiment runs the paper's filter, its sort-and-regenerate resampling included
    config = FilterConfig(particles=args.particles[0], points=args.points, seed=args.seed, resampling="paper")
    print(f"bench threads: results in {out}")
    print(_machine_line())
    print(f"map: {len(world.point_map):,} points; index {args.index} built in {build_s:.2f} s; "
          f"{len(steps)} frames of route {world.localization.name} pre-rendered at {args.points} points")
    print(f"workload: {args.points} points, k <= {config.sensor.k}, R = {config.sensor.radius} m; "
          f"{args.iterations} iterations after {args.warmup} warm-up per cell; {len(cells)} cells"
          + (f"; real-time mode at {args.rate:g} Hz" if args.rate else ""))
    write_json(out / "config.json", {"command": "bench threads", "args": _args_dict(args),
                                            "threads": threads, "strategies": strategies, "cores": cores(),
                                            "world": world.config(), "index_build_s": build_s})
    records: list[dict[str, Any]] = []
    tqdm.monitor_interval = 0  # no monitor thread: it would count as a leak in the thread check
    bar = tqdm(total=len(cells), unit="cell", dynamic_ncols=True, leave=False,
               disable=True if args.quiet else None)  # None: off unless stderr is a terminal
    bar.set_description(_cell_name(cells[0]))
    tqdm.write(_THREADS_HEADER)

    def on_record(rec: dict[str, Any]) -> None:
        records.append(rec)
        write_rows(json_path, records)
        tqdm.write(threads_row(rec))
        if rec["strategy"] == TWO_PROCESS:  # measured before the cells, not one of them
            return
        done = sum(r["strategy"] != TWO_PROCESS for r in records)
        bar.update(1)
        if done < len(cells):
            bar.set_description(_cell_name(cells[done]))

    try:
        thread_scaling(index, world.camera.T_base_camera, steps, world.localization.T_world_base[0], config,
                       strategies, threads, args.particles, args.iterations, args.baseline_iterations,
                       on_record, warmup=args.warmup, rate_hz=args.rate, min_points=args.min_points,
                       ceiling_seconds=args.ceiling_seconds)
    finally:
        bar.close()
    print(f"wrote {json_path}")
    for line in hygiene_lines(records, (py0, threading.active_count()), (os0, os_thread_count())):
        print(line)
    layer = _numba_layer()
    if layer:
        print(f"numba threading layer used by prange: {layer}")
    from rgbd_mcl.viz import plot_thread_scaling

    try:
        plot_thread_scaling([r for r in records if r["strategy"] != TWO_PROCESS], plot_path, cores=cores(),
                            title=f"rgbd-mcl on the simulated apartment, index {args.index}")
    except ConfigError as error:  # no matplotlib: the figures are in the JSON already
        print(f"plot skipped: {error}")
    else:
        print(f"wrote {plot_path}")
    return 0


def _cell_name(cell: Any) -> str:
    return f"{cell.strategy} T={cell.threads} N={cell.particles}"


def _args_dict(args: argparse.Namespace) -> dict[str, Any]:
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items() if k != "run"}


# --------------------------------------------------------------------------------------- bench realtime

_RT_HEADER = (f"{'mode':<18}{'deadline':>9}{'ATE':>14}{'x unc':>7}{'misses':>8}{'miss%':>7} |{'points':>7}"
              f"{'min':>5}{'max':>5} |{'median':>8}{'p95':>8}{'max':>8} ms |{'ns/pair':>8}")


def realtime_row(s: dict[str, Any]) -> str:
    deadline = f"{s['deadline_ms']:.1f}ms" if "deadline_ms" in s else "-"
    misses = s.get("misses")
    extra = ""
    if misses is None and s.get("misses_at"):
        extra = "  would miss: " + ", ".join(f"{n} at {r} Hz" for r, n in s["misses_at"].items())
    ate, std = s.get("ate_rmse_m"), s.get("ate_rmse_std_m")
    spread = f"±{100 * std:.2f}" if std else ""
    return (f"{s['mode']:<18}{deadline:>9}{_fmt(None if ate is None else 100 * ate, '.2f', 6)}{spread:>6}cm"
            f"{_fmt(s.get('ate_vs_unconstrained'), '.2f', 7)}{_fmt(misses, 'd', 8)}"
            f"{_fmt(None if misses is None else 100 * s['miss_rate'], '.1f', 7)} |"
            f"{_fmt(s.get('points_mean'), '.0f', 7)}{_fmt(s.get('points_min'), 'd', 5)}"
            f"{_fmt(s.get('points_max'), 'd', 5)} |{_fmt(s.get('iteration_ms_median'), '.2f', 8)}"
            f"{_fmt(s.get('iteration_ms_p95'), '.2f', 8)}{_fmt(s.get('iteration_ms_max'), '.2f', 8)}    |"
            f"{_fmt(s.get('ns_per_pair'), '.1f', 8)}{extra}")


def run_realtime_bench(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from rgbd_mcl.mcl.filter import FilterConfig
    from rgbd_mcl.mcl.localizer import Localizer
    from rgbd_mcl.parallel import make_executor
    from rgbd_mcl.pipeline.results import write_json
    from rgbd_mcl.studies.realtime import realtime_study

    if not 1 <= args.min_points <= args.max_points:
        raise ConfigError(f"points: expected 1 <= --min-points <= --max-points, got {args.min_points}, "
                          f"{args.max_points}")
    if args.repeats < 1:
        raise ConfigError(f"repeats: expected at least 1 run per mode, got {args.repeats}")
    out = run_folder(args)
    json_path = args.json or out / "realtime.json"
    world, index, steps, build_s = _world(args, args.max_points, args.frames or 10**9)
    threads = args.threads or cores()
    print(f"bench realtime: results in {out}")
    print(_machine_line())
    print(f"route {world.localization.name}: {len(steps)} frames; index {args.index} ({build_s:.2f} s); "
          f"{args.particles} particles, points in [{args.min_points}, {args.max_points}]; "
          f"{args.strategy} with {threads} threads")
    write_json(out / "config.json", {"command": "bench realtime", "args": _args_dict(args),
                                            "cores": cores(), "world": world.config()})
    start = world.localization.T_world_base[0]
    seeds = [args.seed + i for i in range(args.repeats)]
    results: list[dict[str, Any]] = []
    bar = tqdm(total=len(steps) * (2 + len(args.rate)) * len(seeds), unit="it", dynamic_ncols=True, leave=False,
               disable=True if args.quiet else None)
    tqdm.write(_RT_HEADER)
    executor = make_executor(args.strategy, threads)

    def make(seed: int, points: int, deadline: Any = None) -> Localizer:
        config = FilterConfig(particles=args.particles, points=points, seed=seed)
        loc = Localizer(world.point_map, None, world.camera.T_base_camera, config, index=index,
                        executor=executor, deadline=deadline)
        loc.initialize(start)
        return loc

    def on_result(s: dict[str, Any]) -> None:
        results.append({**s, "strategy": args.strategy, "threads": threads, "particles": args.particles,
                        "index": args.index})
        write_rows(json_path, results)
        tqdm.write(realtime_row(s))

    try:
        _warm_up(make, steps, args.max_points)
        realtime_study(make, steps, args.rate, args.min_points, args.max_points, seeds, on_result,
                       on_iteration=lambda _: bar.update(1))
    finally:
        bar.close()
        executor.close()
    print(f"wrote {json_path}")
    return 0


def _warm_up(make: Callable[[int, int], Any], steps: list[Any], points: int) -> None:
    """Load (or compile) the kernels before the first timed run, so that run does not pay for them."""
    loc = make(0, points)
    for s in steps[:3]:
        loc.update_observation(s.timestamp, s.T_odom_base, s.sensor)


# ----------------------------------------------------------------------------------------------- parser


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--index", choices=INDEX_NAMES, default="grid", help="neighbour search (default grid)")
    p.add_argument("--seed", type=validate.SEED, default=0, help="apartment, route, noise and filter seed (default 0)")
    p.add_argument("--out", type=validate.path_arg, default=None, help="results folder (default results/bench-<timestamp>)")
    p.add_argument("--json", type=validate.new_file_arg, default=None, help="records file (default OUT/<command>.json)")
    p.add_argument("--cache-dir", type=validate.path_arg, default=None, help="map cache folder (default ~/.cache/rgbd-mcl)")


def register(subparsers: Any) -> None:
    bench = subparsers.add_parser("bench", help="speed studies on the simulated apartment")
    sub = bench.add_subparsers(dest="bench", required=True)

    t = sub.add_parser("threads", help="the paper's Fig. 8: time per iteration against threads, per strategy")
    _common(t)
    t.add_argument("--particles", type=particle_list, default=[200], help="comma list (default 200)")
    t.add_argument("--points", type=validate.SIM_POINTS, default=500, help="|Z'| per iteration (default 500)")
    t.add_argument("--threads", type=thread_list, default=None,
                   help="a list (1,2,4; 3, is T=3 alone) or a maximum (8 = 1..8); default 1..2x cores, at most 16")
    t.add_argument("--strategies", type=strategy_list, default=None,
                   help=f"comma list of {','.join(STRATEGY_NAMES)} (default all)")
    t.add_argument("--iterations", type=validate.ITERATIONS, default=1000, help="timed iterations per cell (default 1000)")
    t.add_argument("--warmup", type=validate.whole(0, 10_000), default=10, help="untimed iterations before each cell (default 10)")
    t.add_argument("--baseline-iterations", type=validate.whole(0, 10**6), default=50,
                   help="scipy baseline iterations at each T (default 50; 0 disables)")
    t.add_argument("--ceiling-seconds", type=validate.whole(0, 600), default=0,
                   help="first measure the two-process ceiling at each N for about this many seconds per "
                        "side (default 0: not measured); T = 2 rows then give their share of it")
    t.add_argument("--plot", type=validate.new_file_arg, default=None, help="Fig. 8 PNG (default OUT/threads.png)")
    t.add_argument("--rate", type=validate.RATE, default=None,
                   help="real-time mode: adapt the points per iteration to this rate (Hz)")
    t.add_argument("--min-points", type=validate.SIM_POINTS, default=50, help="real-time mode's lowest |Z'| (default 50)")
    t.add_argument("-q", "--quiet", action="store_true", help="no progress bar (none either off a terminal)")
    t.set_defaults(run=run_threads)

    r = sub.add_parser("realtime", help="accuracy (ATE) at target rates against the unconstrained run")
    _common(r)
    r.add_argument("--rate", type=rate_list, default=[30.0, 100.0], help="comma list of Hz (default 30,100)")
    r.add_argument("--strategy", choices=STRATEGY_NAMES, default="pool", help="executor (default pool)")
    r.add_argument("--threads", type=validate.THREADS, default=None, help="threads (default: the core count)")
    r.add_argument("--particles", type=validate.PARTICLES, default=200, help="particles (default 200)")
    r.add_argument("--min-points", type=validate.SIM_POINTS, default=50, help="lowest |Z'| (default 50)")
    r.add_argument("--max-points", type=validate.SIM_POINTS, default=500, help="highest |Z'|, the unconstrained run's (default 500)")
    r.add_argument("--frames", type=validate.whole(1), default=None, help="first frames of the route only (default all)")
    r.add_argument("--repeats", type=validate.whole(1, 1000), default=1,
                   help="runs per mode with filter seeds SEED, SEED+1, ... (default 1); ATE is their mean")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar (none either off a terminal)")
    r.set_defaults(run=run_realtime_bench)
