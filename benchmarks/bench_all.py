"""Quick versions of every figure in the README, each a command that writes JSON, then one table.

`make bench` runs this. Each figure's full command (the one the README quotes) is listed next to its
quick one; the quick ones use fewer seeds, iterations or queries so that all of them fit in 15 minutes
on 2 cores even when the machine is shared (under 2 minutes when it is idle). Times are compared as
ratios (speed-ups, x cKDTree, x scipy): absolute times move with the machine and its load, ratios much
less. Every command's JSON lands in OUT/<figure>.json
and the table in OUT/table.json.

    .venv/bin/python benchmarks/bench_all.py [--out results/bench] [--only route,threads]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "rgbd_mcl"]
BENCH = ROOT / "benchmarks"
SUN3D = ROOT.parent / "shared" / "data" / "sun3d_studyroom"
GLOBAL_SEEDS = 2


@dataclass(frozen=True)
class Figure:
    name: str
    readme: str  # the README's figure, as printed there
    full: str  # the command behind the README's figure
    commands: Callable[[Path], list[list[str]]]  # the quick commands, given OUT
    read: Callable[[Path], str]  # the quick run's figure, from its JSON


def _json(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8"))


def _route(out: Path) -> str:
    s = _json(out / "route.json")
    return (f"ATE {100 * s['ate_rmse_m']:.1f} cm (max {100 * s['ate_max_m']:.1f}), yaw {s['yaw_rmse_deg']:.2f} deg; "
            f"NEES {s['nees_mean']:.2f}, {100 * s['covariance_2sigma_fraction']:.0f} % inside 2 sigma; "
            f"odometry {100 * s['odometry_ate_rmse_m']:.0f} cm")


def _global(out: Path) -> str:
    rows = _json(out / "global.json")
    found = [r["converged_after"] for r in rows]
    ok = [f for f in found if f is not None]
    return f"{len(ok)} of {len(rows)} seeds below 20 cm, after {', '.join(map(str, found))} iterations"


def _kidnap(out: Path) -> str:
    rows = _json(out / "kidnap.json")
    after = [r["recovered_after"] for r in rows]
    alarms = sum(r["false_alarms_before_kidnap"] for r in rows)
    return f"found again after {after} iterations; {alarms} false alarms"


def _push(out: Path) -> str:
    rows = _json(out / "push.json")
    return "; ".join(f"{r['push_m']} m: found again after {r['sideways']['found_after']} frames with the sideways "
                     f"part, {r['travel_only']['found_after']} travel only" for r in rows)


def _twin(out: Path) -> str:
    t = _json(out / "twin.json")
    return (f"ambiguous or wrong: geometry {t['geometry']['ambiguous_or_wrong']:.0%}, "
            f"colour {t['colour']['ambiguous_or_wrong']:.0%} of {t['geometry']['frames']} frames")


def _sun3d(out: Path) -> str:
    s = _json((out / "sun3d" / "latest").resolve() / "summary.json")
    return (f"ATE {100 * s['ate_rmse_m']:.1f} cm (odometry {100 * s['odometry_ate_rmse_m']:.1f} cm), "
            f"NEES {s['nees_mean']:.1f} (dof {s['nees_dof']})")


def _map_scale(out: Path) -> str:
    rows = _json(out / "mapscale.json")["rows"]
    big, small = rows[-1], rows[0]
    return (f"{big['points']:,} points: cached start {big['start_s']:.2f} s (read + build "
            f"{big['read_s'] + big['build_s']:.1f} s), {big['index_resident_bytes'] / big['points']:.0f} / "
            f"{big['resident_after_queries_bytes'] / big['points'] - 24:.0f} B a point beyond the points, find near "
            f"one place {big['local_query_ns']:.0f} ns ({small['local_query_ns']:.0f} at {small['points']:,})")


def _pipeline(out: Path) -> str:
    rows = _json(out / "pipeline.json")
    return "; ".join(f"{r['recording']} {'prefetched' if r['prefetch'] else 'in the loop'} "
                     f"{r['frames_per_s']:.1f} frames/s" for r in rows)


def _threads(out: Path) -> str:
    from rgbd_mcl.studies.baseline import BASELINE
    from rgbd_mcl.studies.ceiling import TWO_PROCESS

    records = _json(out / "threads.json")
    ceiling = next((r["ceiling"] for r in records if r["strategy"] == TWO_PROCESS), None)
    recs = [r for r in records if r["strategy"] not in (BASELINE, TWO_PROCESS)]
    one = next(r for r in recs if r["threads"] == 1 and r["strategy"] == "serial")
    parts = [f"{one['median_ms']:.1f} ms on one thread, {one.get('vs_baseline') or float('nan'):.0f}x scipy"]
    for r in recs:
        if r["threads"] == 2:
            share = f" ({100 * r['ceiling_fraction']:.0f} % of the ceiling)" if "ceiling_fraction" in r else ""
            parts.append(f"{r['strategy']} {r['speedup']:.2f}x on two{share}")
    if ceiling is not None:
        parts.append(f"two-process ceiling {ceiling:.2f}x")
    return "; ".join(parts)


def _approximate(name: str) -> Callable[[Path], str]:
    """The figure of an approximate index's run: ms per iteration on two threads at each N and strategy."""

    def read(out: Path) -> str:
        two = sorted((r for r in _json(out / f"{name}.json") if r["threads"] == 2),
                     key=lambda r: (r["particles"], r["strategy"]))
        return ", ".join(f"{r['median_ms']:.2f} ms ({r['particles']} particles, {r['strategy']}, "
                         f"{r['speedup']:.2f}x on two)" for r in two)

    return read


def _bench_threads(name: str, index: str, particles: str, strategies: str, iterations: int, warmup: int,
                   *extra: str) -> Callable[[Path], list[list[str]]]:
    """The quick ``bench threads`` run of one figure, 500 points on 1 and 2 threads, writing OUT/<name>.json."""

    def commands(out: Path) -> list[list[str]]:
        return [[*CLI, "bench", "threads", "--index", index, "--particles", particles, "--points", "500",
                 "--threads", "1,2", "--strategies", strategies, "--iterations", str(iterations), "--warmup",
                 str(warmup), *(extra or ("--baseline-iterations", "0")), "--out", str(out / f"{name}-run"),
                 "--json", str(out / f"{name}.json")]]

    return commands


def _realtime(out: Path) -> str:
    rows = _json(out / "realtime.json")
    rows = rows if isinstance(rows, list) else rows.get("modes", [])
    parts = []
    for r in rows:
        ate = r.get("ate_rmse_m")
        miss = f", {100 * r['miss_rate']:.1f} % misses" if "miss_rate" in r else ""
        parts.append(f"{r['mode']}: {100 * ate:.2f} cm{miss}" if ate is not None else f"{r['mode']}{miss}")
    return "; ".join(parts)


def _neighbours(out: Path) -> str:
    n = _json(out / "neighbours.json")["indexes"]
    kd = n["cKDTree"]["find_ns"]
    return ", ".join(f"{name} {kd / v['kernel_ns']:.0f}x" for name, v in n.items() if v["kernel_ns"]) + " faster than cKDTree"


def _soak(out: Path) -> str:
    rows = _json(out / "soak.json")
    growth = max(r["rss_growth_mb"] for r in rows)
    steady = all(r["os_threads_warm"] == r["os_threads_end"] for r in rows)
    return f"RSS growth <= {growth:.2f} MB over {rows[0]['iterations']:,} iterations; threads constant: {steady}"


def _sun3d_commands(out: Path) -> list[list[str]]:
    d, ply, odom = SUN3D, out / "sun3d.ply", out / "sun3d-odometry.txt"
    gt = d / "query" / "groundtruth_map_aligned.txt"
    return [
        [*CLI, "map", "build", str(d / "map"), "--depth-scale", "1000", "-o", str(ply), "-q"],
        [*CLI, "odometry", "simulate", str(gt), "-o", str(odom), "--drift-axis", "0 -1 0"],
        [*CLI, "localize", str(d / "query"), "--map", str(ply), "--odometry", str(odom), "--depth-scale", "1000",
         "--groundtruth", str(gt), "--state", "6dof", "--particles", "400", "--points", "400", "--index", "lookup",
         "--out", str(out / "sun3d"), "-q"],
    ]


FIGURES = [
    Figure("route", "ATE RMSE 0.45 cm (max 3.1 cm), yaw 0.14 deg, NEES 3.26, 86 % inside 2 sigma; odometry alone "
                    "44 cm",
           "rgbd-mcl demo --json route.json",
           lambda o: [[*CLI, "demo", "--out", str(o / "route-run"), "--json", str(o / "route.json")]], _route),
    Figure("global", "10 of 10 seeds below 20 cm within 50 iterations (after 5-13)",
           "benchmarks/bench_global.py --seeds 10 --json global.json",
           # 20 iterations see a convergence within 10 (seeds 0 and 1 converge after 7)
           lambda o: [[sys.executable, str(BENCH / "bench_global.py"), "--seeds", str(GLOBAL_SEEDS),
                       "--iterations", "20", "--json", str(o / "global.json")]], _global),
    Figure("kidnap", "back below 20 cm after 3-28 iterations in 10 of 10 seeds; no false alarm",
           "benchmarks/bench_kidnap.py --seeds 10 --normal --json kidnap.json",
           # 60 iterations after the kidnapping see a recovery within the target's 50
           lambda o: [[sys.executable, str(BENCH / "bench_kidnap.py"), "--seeds", "1", "--after", "60",
                       "--json", str(o / "kidnap.json")]],
           _kidnap),
    Figure("push", "found again 1-22 frames after a sideways jump of 0.2-1.0 m (median 4), travel only 15-80 "
                   "(median 29)",
           "benchmarks/bench_push.py --seeds 3",
           lambda o: [[sys.executable, str(BENCH / "bench_push.py"), "--seeds", "1", "--push", "0.5",
                       "--json", str(o / "push.json")]],
           _push),
    Figure("twin", "geometry alone ambiguous or wrong in 11 % of bedroom frames, colour in none",
           "benchmarks/bench_twin_rooms.py --trials 10 --json twin.json",
           lambda o: [[sys.executable, str(BENCH / "bench_twin_rooms.py"), "--trials", "2", "--json", str(o / "twin.json")]],
           _twin),
    Figure("sun3d", "6-DOF ATE RMSE 2.7-3.6 cm (seeds 0-4) against the map-aligned reference, NEES 4.5-5.8",
           "map build + odometry simulate + localize (the same three commands)", _sun3d_commands, _sun3d),
    Figure("pipeline", "SUN3D 39.1 frames/s prefetched against 31.3 in the loop; sim export 66.9 against 46.7",
           "benchmarks/bench_pipeline.py --repeats 3 --json pipeline.json",
           lambda o: [[sys.executable, str(BENCH / "bench_pipeline.py"), "--repeats", "1", "--only", "sun3d",
                       "--json", str(o / "pipeline.json")]], _pipeline),
    Figure("threads", "17.6 ms on one thread, 23x scipy; pool 1.72x, prange 1.78x on two (87 %, 90 % of the "
                      "two-process ceiling, 1.98x)",
           "rgbd-mcl bench threads --particles 200 --points 500 --threads 1,2,3,4 --ceiling-seconds 2 --json threads.json",
           _bench_threads("threads", "grid", "200", "serial,pool,prange", 30, 3, "--baseline-iterations", "3",
                          "--ceiling-seconds", "1"), _threads),
    Figure("lookup", "lookup index on two threads (pool): 2.8 ms (200 particles), 94 ms (10,000, 1.96x)",
           "rgbd-mcl bench threads --index lookup --particles 200,10000 --threads 1,2 --strategies pool --json lookup.json",
           _bench_threads("lookup", "lookup", "200,10000", "pool", 10, 3), _approximate("lookup")),
    Figure("field", "field index on two threads: 0.70-0.95 ms (200 particles, prange), 18.4-21.4 ms (10,000, "
                    "pool: 47-54 Hz)",
           "rgbd-mcl bench threads --index field --particles 200,10000 --threads 1,2 --strategies pool,prange "
           "--iterations 200 --baseline-iterations 0 --ceiling-seconds 2 --json field.json",
           _bench_threads("field", "field", "200,10000", "pool,prange", 40, 5), _approximate("field")),
    Figure("realtime", "30 Hz: no miss, no accuracy cost; 100 Hz: 0.8 % misses, 0.33 cm (0.30 unconstrained)",
           "rgbd-mcl bench realtime --rate 30,100 --json realtime.json",
           lambda o: [[*CLI, "bench", "realtime", "--rate", "30,100", "--frames", "150",
                       "--out", str(o / "realtime-run"), "--json", str(o / "realtime.json")]], _realtime),
    Figure("neighbours", "per query: grid 330 ns, octree 462 ns, lookup 12 ns; cKDTree 1.17 us (3.5x, 2.5x, 98x)",
           "benchmarks/bench_neighbour_search.py --repeats 9 --json neighbours.json",
           lambda o: [[sys.executable, str(BENCH / "bench_neighbour_search.py"), "--queries", "20000", "--repeats", "3",
                       "--json", str(o / "neighbours.json")]], _neighbours),
    Figure("mapscale", "10^7 points: cached start 0.18 s (read + build 10.6 s), 40 / 25 B a point beyond the "
                       "points (built / cached), find near one place 1401 ns (2186 at 10^5)",
           "benchmarks/bench_map_scale.py --json scale.json --plot scale.png",
           lambda o: [[sys.executable, str(BENCH / "bench_map_scale.py"), "--sizes", "1e5,1e6",
                       "--json", str(o / "mapscale.json")]], _map_scale),
    Figure("soak", "100,000 iterations per strategy: RSS growth <= 0.06 MB, thread count constant",
           "benchmarks/soak.py --iterations 100000 --json soak.json",
           lambda o: [[sys.executable, str(BENCH / "soak.py"), "--iterations", "600", "--warmup", "100",
                       "--json", str(o / "soak.json")]], _soak),
]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    parser.add_argument("--only", default=None, help=f"comma list of {','.join(f.name for f in FIGURES)}")
    args = parser.parse_args()
    chosen = [f for f in FIGURES if args.only is None or f.name in args.only.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    table = []
    for fig in chosen:
        if fig.name == "sun3d" and not SUN3D.is_dir():
            table.append({"figure": fig.name, "readme": fig.readme, "quick": f"skipped: no {SUN3D}", "s": 0.0})
            continue
        t0 = time.perf_counter()
        try:
            for cmd in fig.commands(args.out):
                subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
            quick = fig.read(args.out)
        except (subprocess.CalledProcessError, OSError, KeyError, ValueError, StopIteration) as e:
            quick = f"failed: {e}"
        row = {"figure": fig.name, "readme": fig.readme, "quick": quick, "full": fig.full,
               "s": round(time.perf_counter() - t0, 1)}
        table.append(row)
        print(f"{fig.name:<10} {row['s']:6.0f} s  {quick}\n{'':<19}README: {fig.readme}", flush=True)
        (args.out / "table.json").write_text(json.dumps(table, indent=2) + "\n")
    return 0 if all(not r["quick"].startswith("failed") for r in table) else 1


if __name__ == "__main__":
    sys.exit(main())
